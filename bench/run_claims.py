"""Claims: which live queue runner (bench/long_runs.py) is training which run, one small JSON file per run under
the runs folder's ``claims/``. A claim names its runner's pid; a claim whose pid is gone (a runner that died with
its machine, or was killed) is stale and counts for nothing, so a crash never blocks a run for good."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path


def live_claimant(f: Path, me: int) -> int | None:
    """The pid of the live runner, other than ``me``, that claim file ``f`` names, else None."""
    try:
        pid = int(json.loads(f.read_text())["pid"])
    except (OSError, ValueError, KeyError):
        return None
    if pid == me:
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None  # (a runner that died, with the machine or a kill: its claim is stale)
    except PermissionError:
        pass
    return pid


def claimed_elsewhere(files: list[Path], me: int) -> int | None:
    """The pid of another live runner holding one of ``files``, else None."""
    return next((pid for f in files if (pid := live_claimant(f, me)) is not None), None)


def claim(files: list[Path], core: str) -> list[Path]:
    """Write this runner's claim to each of ``files`` and return them (for :func:`release`)."""
    for f in files:
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(json.dumps({"pid": os.getpid(), "core": core, "since": time.strftime("%F %T")}))
    return files


def release(files: list[Path]) -> None:
    """Remove this runner's claims (not one another runner has written since)."""
    for f in files:
        if live_claimant(f, os.getpid()) is None:
            f.unlink(missing_ok=True)
