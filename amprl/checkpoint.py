"""Checkpoints: one file with the whole training state, written atomically, loaded without running code.

Format: ``torch.save`` of a dict of tensors and plain Python values (numpy arrays are stored as
tensors), read back with ``torch.load(weights_only=True)``, which refuses anything else. Written to
``<name>.tmp`` then renamed over ``<name>``, so a crash never leaves a half-written checkpoint.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from amprl.errors import AmprlError

FORMAT = "amprl-checkpoint"
VERSION = 1


def to_torch_tree(x):
    if isinstance(x, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(x))
    if isinstance(x, dict):
        return {k: to_torch_tree(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(to_torch_tree(v) for v in x)
    if isinstance(x, np.generic):
        return x.item()
    return x


def to_numpy_tree(x):
    if torch.is_tensor(x):
        return x.numpy()
    if isinstance(x, dict):
        return {k: to_numpy_tree(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(to_numpy_tree(v) for v in x)
    return x


def save_checkpoint(state: dict, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"format": FORMAT, "version": VERSION, **to_torch_tree(state)}, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if not path.exists():
        raise AmprlError(f"{path}: no checkpoint there")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise AmprlError(f"{path}: not a loadable amprl checkpoint: {e}") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise AmprlError(f"{path}: not an amprl checkpoint")
    if state.get("version") != VERSION:
        raise AmprlError(f"{path}: checkpoint version {state.get('version')}, this amprl reads {VERSION}")
    return state
