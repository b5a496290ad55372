"""The run folder: its files, its lock, and the rules that keep it consistent with its checkpoint.

    config.yaml              the resolved config the run trains with (rewritten on resume)
    checkpoint.pt            the whole training state, written atomically (:mod:`amprl.checkpoint`)
    metrics.jsonl            one JSON row per finished iteration, ``iteration`` 1, 2, 3, … each once
    metrics.superseded.jsonl rows a crash left past the last checkpoint, moved here on resume
    history.jsonl            one row per start / resume: time, samples, config changes (old → new)
    tb/                      TensorBoard events (events past the checkpoint are purged on resume)
    run.lock                 held (``flock``) by the one process training in the folder
    discriminator.pt         cluster runs: the discriminator service's own checkpoint
    cluster.json, logs/      cluster runs: the run id and Redis URL; one log per role

A crash (kill -9, power loss) can leave rows in ``metrics.jsonl`` for iterations the checkpoint
does not have, and a torn last line. Resuming moves those rows to ``metrics.superseded.jsonl``,
drops the torn line, and starts TensorBoard with ``purge_step`` so that every iteration appears
once in both. The lock is a kernel ``flock``: it dies with its process, so a lock left by a
killed run is stale by construction and is taken over.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import socket
import time
from pathlib import Path

import numpy as np

from amprl.errors import AmprlError

CONFIG = "config.yaml"
CHECKPOINT = "checkpoint.pt"
METRICS = "metrics.jsonl"
SUPERSEDED = "metrics.superseded.jsonl"
HISTORY = "history.jsonl"
TB = "tb"
LOCK = "run.lock"
DISC_CHECKPOINT = "discriminator.pt"
RUN_FILES = (CONFIG, CHECKPOINT, CHECKPOINT + ".tmp", METRICS, SUPERSEDED, HISTORY, TB, DISC_CHECKPOINT,
             DISC_CHECKPOINT + ".tmp")


def run_config_path(run_dir: str | Path) -> Path:
    """``run_dir``'s config.yaml, or the one-line error that ``run_dir`` is not a run folder (no torch imported:
    the commands that open a run say so before their seconds of imports)."""
    path = Path(run_dir) / CONFIG
    if not path.exists():
        raise AmprlError(f"{run_dir}: not a run folder (no {CONFIG})")
    return path


def check_new_run_folder(run_dir: Path, overwrite: bool) -> None:
    """Raise unless ``run_dir`` can receive a new run (``overwrite``: an old run there may be replaced)."""
    if run_dir.exists() and not run_dir.is_dir():
        raise AmprlError(f"--out {run_dir}: is a file, not a folder")
    if not run_dir.exists():
        parent = next((p for p in run_dir.parents if p.exists()), None)
        if parent is not None and not parent.is_dir():
            raise AmprlError(f"--out {run_dir}: {parent} is a file, not a folder")
        if parent is not None and not os.access(parent, os.W_OK):
            raise AmprlError(f"--out {run_dir}: cannot create a folder in {parent} (not writable)")
        return
    if not os.access(run_dir, os.W_OK):
        raise AmprlError(f"--out {run_dir}: folder is not writable")
    held = [f for f in RUN_FILES if (run_dir / f).exists()]
    if not held or overwrite:
        return
    if (run_dir / CHECKPOINT).exists():
        raise AmprlError(f"{run_dir} already holds a run; pass --resume {run_dir} to continue it, --overwrite to "
                         "replace it, or another --out")
    raise AmprlError(f"{run_dir} holds a run that was started but never checkpointed ({', '.join(held)}); pass "
                     "--overwrite to start it clean, or another --out")


class RunLock:
    """An exclusive lock on a run folder for the life of the process that trains in it."""

    def __init__(self, run_dir: Path):
        self.path = run_dir / LOCK
        self.fd: int | None = None

    def acquire(self) -> "RunLock":
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 4096).decode(errors="replace").strip() or "another process"
                os.close(fd)
                raise AmprlError(f"{self.path.parent} is in use by {holder}; wait for it to finish or stop it "
                                 "first") from None
            try:  # the holder we waited on may have removed the file: then lock the new one
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"amprl pid {os.getpid()} on {socket.gethostname()} since {time.strftime('%Y-%m-%d %H:%M:%S')}".encode())
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is not None:
            self.path.unlink(missing_ok=True)
            os.close(self.fd)
            self.fd = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def clear_run_files(run_dir: Path) -> None:
    """Remove a previous run's files (``--overwrite``); other files in the folder are left alone."""
    for f in RUN_FILES:
        p = run_dir / f
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()


def write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def append_history(run_dir: Path, event: str, **fields) -> None:
    row = {"event": event, "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "pid": os.getpid(), **fields}
    with open(run_dir / HISTORY, "a") as f:
        f.write(json.dumps(row) + "\n")


def read_history(run_dir: Path) -> list[dict]:
    p = Path(run_dir) / HISTORY
    return [json.loads(x) for x in p.read_text().splitlines() if x.strip()] if p.exists() else []


def parse_metrics(path: Path) -> tuple[list[dict], bool]:
    """Rows of a metrics file, and whether it ends in a line without its newline (a write a crash
    cut short: dropped if it is not valid JSON, kept if it is).

    A bad line anywhere but at the end is corruption, not a crash: an error naming the line."""
    if not path.exists():
        return [], False
    *complete, tail = path.read_text().split("\n")
    rows = []
    for i, line in enumerate(complete):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                raise AmprlError(f"{path}, line {i + 1}: not a JSON metrics row") from None
    if not tail.strip():
        return rows, False
    try:
        rows.append(json.loads(tail))
    except json.JSONDecodeError:
        pass
    return rows, True


def reconcile_metrics(run_dir: Path, iteration: int) -> int:
    """Make ``metrics.jsonl`` hold iterations 1…``iteration`` (the checkpoint's) once each.

    Rows past the checkpoint, and a repeated iteration's older row, move to ``metrics.superseded.jsonl``;
    a torn last line is dropped. Returns the number of rows moved."""
    path = run_dir / METRICS
    rows, torn = parse_metrics(path)
    keep: dict[int, dict] = {}
    moved = []
    for r in rows:
        it = int(r.get("iteration", -1))
        if it > iteration or it < 1:
            moved.append(r)
        else:
            if it in keep:
                moved.append(keep[it])
            keep[it] = r
    if not moved and not torn:
        return 0
    if moved:
        with open(run_dir / SUPERSEDED, "a") as f:
            for r in moved:
                f.write(json.dumps({**r, "superseded_at_iteration": iteration}) + "\n")
    write_text_atomic(path, "".join(json.dumps(keep[k]) + "\n" for k in sorted(keep)))
    return len(moved)


class MetricsLogger:
    """Appends a row per iteration to ``metrics.jsonl`` and its scalars to TensorBoard (step = samples).

    ``resume_samples``: the checkpoint's sample count; TensorBoard events after it are purged."""

    def __init__(self, run_dir: Path, resume_samples: int | None = None):
        from torch.utils.tensorboard import SummaryWriter

        self.jsonl = open(run_dir / METRICS, "a", buffering=1)
        purge = None if resume_samples is None else resume_samples + 1
        self.tb = SummaryWriter(str(run_dir / TB), purge_step=purge)

    def log(self, m: dict) -> None:
        self.jsonl.write(json.dumps(m) + "\n")
        step = m["samples"]
        for k, v in m.items():
            if isinstance(v, (int, float)) and not isinstance(v, bool) and k not in ("samples", "wall_time") and np.isfinite(v):
                self.tb.add_scalar(k, v, step)
        self.tb.flush()  # on disk before the checkpoint that follows: a crash loses no checkpointed event

    def close(self) -> None:
        self.jsonl.close()
        self.tb.close()
