"""Opening a run folder, to start a run or to continue one, for both drivers: the embedded trainer
(``amprl train``) and the cluster's learner. One set of guards and one-line errors, one clean-up on a failed
start, the same history events; the folder's files are :mod:`amprl.run_folder`'s.

* **start** (:func:`start_run`): the folder is checked (:func:`amprl.run_folder.check_new_run_folder`), then the
  driver is built (clips loaded, env and networks made) before anything is written, so a bad clip or config
  leaves no folder behind; a folder this call created is removed again if the start fails after that.
* **resume** (:func:`resume_run`): the checkpoint must be the same driver's and its saved config valid for this
  amprl, and what differs from the requested config must be allowed to change
  (:data:`amprl.config_resume.RESUME_MAY_CHANGE`); the request is checked before the lock is taken (a mistake is
  reported even while another process trains in the folder) and again under it.

Both hold the folder's lock (:class:`amprl.run_folder.RunLock`) for as long as the ``with`` body runs.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from amprl.checkpoint import load_checkpoint
from amprl.config import Config
from amprl.config_resume import resume_changes
from amprl.errors import AmprlError
from amprl.provenance import host_facts
from amprl.run_folder import (CHECKPOINT, CONFIG, RunLock, append_history, check_new_run_folder, clear_run_files,
                              reconcile_metrics, run_config_path, write_text_atomic)

# how to continue a run written by each driver (a checkpoint without "driver" is the embedded trainer's)
CONTINUE_WITH = {"embedded": "amprl train --resume {run}", "cluster": "amprl cluster up --resume --out {run}"}


def checkpoint_state(run_dir: Path, cfg: Config, driver: str) -> tuple[dict, dict]:
    """The folder's checkpoint and what ``cfg`` changes in its saved config; one-line errors for a checkpoint of
    the other driver, a saved config this amprl cannot read, or a change that is not allowed."""
    state = load_checkpoint(run_dir / CHECKPOINT)
    written_by = state.get("driver", "embedded")
    if written_by != driver:
        raise AmprlError(f"{run_dir} was trained by the {written_by} driver; continue it with "
                         f"{CONTINUE_WITH.get(written_by, CONTINUE_WITH['embedded']).format(run=run_dir)}")
    try:
        saved = Config.from_saved(state["config"])
    except Exception as e:
        raise AmprlError(f"{run_dir / CHECKPOINT}: its saved config is not valid for this amprl: {e}") from None
    if saved.retired:
        held = ", ".join(f"{k}={v!r}" for k, v in saved.retired.items())
        raise AmprlError(f"{run_dir} trained with {held}, an option this amprl no longer has (docs/changelog.md): "
                         "it evaluates and renders, but cannot be resumed")
    return state, resume_changes(saved, cfg)


def _close(obj: Any) -> None:
    close = getattr(obj, "close", None)
    if close is not None:
        close()


@contextmanager
def start_run(cfg: Config, run_dir: str | Path, build: Callable[[], Any], overwrite: bool = False,
              restart: bool = False, history: dict | None = None, device: str = "cpu") -> Iterator[Any]:
    """A new run in ``run_dir``: yields ``build()`` while holding the folder's lock. ``restart``: the folder is
    this run's, started but never checkpointed (the cluster learner's restart): it is started again in place,
    its earlier metrics rows superseded. ``history``: extra fields of the start event, which also records the
    machine (:func:`amprl.provenance.host_facts` of the learner's ``device``)."""
    run_dir, history = Path(run_dir), {**(history or {}), "host": host_facts(cfg.train.precision, device)}
    if not restart:
        check_new_run_folder(run_dir, overwrite)
    obj = build()  # loads the clips and builds the env: nothing written yet
    created = not run_dir.exists()
    try:
        try:
            run_dir.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise AmprlError(f"--out {run_dir}: cannot create the run folder ({e.strerror})") from None
        lock = RunLock(run_dir).acquire()
    except BaseException:
        _close(obj)
        if created:
            shutil.rmtree(run_dir, ignore_errors=True)
        raise
    try:
        try:
            if overwrite:
                clear_run_files(run_dir)
            if restart:
                history["superseded_metrics_rows"] = reconcile_metrics(run_dir, 0)
            write_text_atomic(run_dir / CONFIG, cfg.to_yaml())
            append_history(run_dir, "restart" if restart else "start", samples=0, iteration=0,
                           **({} if restart else {"overwrite": overwrite}), **history)
        except BaseException:
            if created:
                shutil.rmtree(run_dir, ignore_errors=True)
            raise
        yield obj
    finally:
        _close(obj)
        lock.release()


@contextmanager
def resume_run(run_dir: str | Path, cfg: Config, build: Callable[[dict], Any], driver: str = "embedded",
               history: dict | None = None, device: str = "cpu") -> Iterator[tuple[Any, dict]]:
    """Continue the run in ``run_dir``: yields ``(build(checkpoint state), changes)`` while holding the lock.
    ``build`` returns the driver with the state loaded (its ``iteration``, ``samples`` and ``incarnation``
    set); allowed changes are written to ``config.yaml`` and recorded in ``history.jsonl``; metrics rows past
    the checkpoint are superseded; the resume event records the machine, as :func:`start_run`'s does."""
    run_dir = Path(run_dir)
    run_config_path(run_dir)
    checkpoint_state(run_dir, cfg, driver)  # a mistake in the request is reported even while the folder is held
    with RunLock(run_dir):
        state, changes = checkpoint_state(run_dir, cfg, driver)  # again under the lock: it may have moved on
        obj = build(state)
        try:
            superseded = reconcile_metrics(run_dir, obj.iteration)
            write_text_atomic(run_dir / CONFIG, cfg.to_yaml())
            append_history(run_dir, "resume", samples=obj.samples, iteration=obj.iteration,
                           incarnation=obj.incarnation, superseded_metrics_rows=superseded,
                           changes={k: {"old": o, "new": n} for k, (o, n) in changes.items()},
                           host=host_facts(cfg.train.precision, device), **(history or {}))
            yield obj, changes
        finally:
            _close(obj)
