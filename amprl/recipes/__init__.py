"""Shipped configurations (``amprl train --config NAME``): YAML files of overrides in this folder.

``deepmimic``: the authors' single-clip AMP recipe (xbpeng/DeepMimic ``args/train_amp_humanoid3d_*_args.txt``
and ``data/agents/ct_agent_humanoid_amp.txt``), in amprl's units; each line cites its source.
"""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent


def recipe_names() -> list[str]:
    return sorted(p.stem for p in HERE.glob("*.yaml"))


def recipe_path(name: str) -> Path | None:
    """The shipped YAML called ``name`` (without .yaml), or None."""
    p = HERE / f"{name}.yaml"
    return p if p.is_file() and "/" not in name else None
