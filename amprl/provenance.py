"""What a run's numbers depend on beyond its config: the machine and packages each piece of it ran on.

A run folder's ``history.jsonl`` records, at every start and resume, a ``host`` field (:func:`host_facts`):
the precision the networks ran in (``train.precision`` resolved on that machine: ``auto`` is bf16 on a CPU with
AVX-512 BF16 and fp32 on one without), the CPU's vector unit as torch dispatches to it, and the package
versions. The same seed and config give bit-identical runs on one kind of machine and different draws across
kinds, so a result over seeds must say where each seed ran; :func:`run_hosts` summarises a folder's pieces
for the learning suites' curve points (``bench/learning_suite.py``).
"""

from __future__ import annotations

import platform
from pathlib import Path

from amprl.nn.precision import Precision, resolve_precision
from amprl.run_folder import read_history

HOST_KEYS = ("precision", "cpu", "torch", "mujoco", "python")


def host_facts(precision: Precision, device: str = "cpu") -> dict:
    """This process's machine and packages, as a run's history records them."""
    import mujoco
    import torch

    return {"precision": resolve_precision(precision, device), "device": str(device),
            "cpu": torch.backends.cpu.get_cpu_capability(), "torch": torch.__version__,
            "mujoco": mujoco.__version__, "python": platform.python_version()}


def run_hosts(run_dir: Path) -> dict:
    """Per key of :data:`HOST_KEYS`, the values the folder's pieces ran with, joined by ``+`` in the order they
    first appear (``"bf16+fp32"``: a run resumed on another kind of machine); ``{}`` for a run whose history
    predates the record."""
    seen: dict[str, list[str]] = {}
    for event in read_history(run_dir):
        for key, value in (event.get("host") or {}).items():
            if key in HOST_KEYS and str(value) not in seen.setdefault(key, []):
                seen[key].append(str(value))
    return {key: "+".join(values) for key, values in seen.items()}
