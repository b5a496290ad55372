"""``amprl sweep SWEEP.yaml``: hyper-parameter and motion sweeps on Ray Tune.

Each trial is one embedded run (``driver: embedded``) or one small local cluster (``driver:
cluster``, ``amprl cluster up`` on the trial's node) of ``samples`` env steps with the sweep's
``base`` overrides plus the trial's point of the ``grid``. Trials report style reward, task reward
and episode length per iteration, and at the end ``amprl eval``'s pose error and episode length.
Every trial's run folder is ``OUT/runs/<trial>``: a normal amprl run folder (eval, render, plot).
A sweep stopped midway (Ctrl-C, a lost node) continues with ``--resume``: finished trials are
kept, unfinished ones continue from their run folder's checkpoint.
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from amprl.config import Config
from amprl.errors import AmprlError

REPORTED = ("style_reward", "task_reward", "episode_length", "pose_error_m", "task_return", "eval_episode_length", "fall_rate")


class SweepConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field("sweep", description="experiment name (folder under the output directory)")
    samples: int = Field(200_000, ge=1, description="env steps per trial (train.max_samples)")
    metric: Literal["style_reward", "task_reward", "episode_length", "pose_error_m", "task_return"] = Field(
        "pose_error_m", description="what ranks the trials (final values)")
    mode: Literal["min", "max"] | None = Field(None, description="default: min for pose_error_m, else max")
    base: dict[str, Any] = Field(default_factory=dict, description="config overrides of every trial (dotted keys)")
    grid: dict[str, list[Any]] = Field(default_factory=dict, description="dotted key → values; every combination is a trial")
    repeats: int = Field(1, ge=1, description="trials per grid point, with seeds train.seed + 0, 1, …")
    driver: Literal["embedded", "cluster"] = Field("embedded", description="each trial an embedded run or a local cluster")
    actors: int = Field(1, ge=1, description="driver cluster: actor processes per trial")
    cpus_per_trial: float = Field(1.0, gt=0, description="Ray resources of one trial")
    gpus_per_trial: float = Field(0.0, ge=0)
    eval_episodes: int = Field(8, ge=1, description="amprl eval episodes at the end of each trial")
    max_concurrent: int | None = Field(None, ge=1, description="trials at once (default: as resources allow)")

    @field_validator("grid")
    @classmethod
    def _nonempty(cls, v):
        for k, vals in v.items():
            if not isinstance(vals, list) or not vals:
                raise ValueError(f"grid.{k} must be a non-empty list of values")
        return v

    @property
    def direction(self) -> str:
        return self.mode or ("min" if self.metric == "pose_error_m" else "max")

    def points(self) -> list[dict[str, Any]]:
        keys = list(self.grid)
        combos = itertools.product(*[self.grid[k] for k in keys]) if keys else [()]
        return [dict(zip(keys, c)) for c in combos]

    def overrides(self, point: dict[str, Any], repeat: int) -> list[str]:
        """``--set`` strings of one trial (values as JSON, which the config parser reads as YAML)."""
        # a trial overlaps collection with its update only when its Ray budget holds the collector's core too
        # (Ray does not pin trials: train.overlap=auto would see every core of the node)
        values = {"train.overlap": "auto" if self.cpus_per_trial >= 2 else False, **self.base, **point}
        seed = int(values.get("train.seed", 0)) + repeat
        values = {**values, "train.seed": seed}
        return [f"{k}={json.dumps(v)}" for k, v in values.items()]


def load_sweep(path: Path) -> SweepConfig:
    try:
        raw = yaml.safe_load(Path(path).read_text()) or {}
    except OSError as e:
        raise AmprlError(f"{path}: cannot read the sweep file ({e.strerror})") from None
    except yaml.YAMLError as e:
        raise AmprlError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(raw, dict):
        raise AmprlError(f"{path}: a sweep file is a mapping (name, samples, metric, base, grid, …)")
    try:
        sweep = SweepConfig.model_validate(raw)
    except ValidationError as e:
        err = e.errors()[0]
        where = ".".join(str(x) for x in err["loc"]) or "(top level)"
        raise AmprlError(f"{path}: {where}: {err['msg']} (got {err.get('input')!r})") from None
    for point in sweep.points():  # every trial's config must be valid before anything starts
        try:
            Config.load(overrides=sweep.overrides(point, 0))
        except AmprlError as e:
            raise AmprlError(f"{path}: trial {point}: {e}") from None
    return sweep


# ---------------------------------------------------------------------------------------- one trial
def run_trial(sets: list[str], run_dir: Path, samples: int, driver: str, actors: int, eval_episodes: int, report) -> dict:
    """Train (or continue training) the run in ``run_dir``; ``report(metrics)`` after each
    iteration; returns the final metrics with the evaluation."""
    from amprl.eval import evaluate
    from amprl.run_folder import CHECKPOINT, MetricsLogger

    run_dir = Path(run_dir)
    last: dict = {}
    if driver == "embedded":
        from amprl.train import new_run, resumed_run

        resume = (run_dir / CHECKPOINT).exists()
        opened = resumed_run(run_dir, [f"train.max_samples={samples}"]) if resume else new_run(
            Config.load(overrides=[*sets, f"train.max_samples={samples}"]), run_dir, overwrite=run_dir.exists())
        with opened as got:
            trainer = got[0] if isinstance(got, tuple) else got
            logger = MetricsLogger(run_dir, resume_samples=trainer.samples if resume else None)
            try:
                while trainer.samples < samples:
                    m = trainer.train_iteration()
                    logger.log(m)
                    last = {k: m[k] for k in ("style_reward", "task_reward", "episode_length") if k in m}
                    report({**last, "samples": trainer.samples})
                    if trainer.iteration % trainer.cfg.train.checkpoint_every == 0:
                        trainer.save()
                trainer.save()
            finally:
                logger.close()
    else:
        resume = (run_dir / CHECKPOINT).exists()
        how = ["--resume"] if resume else ["--overwrite", *[a for s in sets for a in ("--set", s)]]
        cmd = [sys.executable, "-m", "amprl.cli.main", "cluster", "up", "--out", str(run_dir), "--actors", str(actors),
               "--max-samples", str(samples), *how, "--set", "cluster.replay_port=0", "--set", "cluster.learner_port=0",
               "--set", "cluster.discriminator_port=0"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"cluster trial failed ({r.returncode}): {r.stderr.strip()[-500:]}")
        rows = [json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines() if x.strip()]
        last = {k: rows[-1][k] for k in ("style_reward", "task_reward", "episode_length")}
    ev = evaluate(run_dir, episodes=eval_episodes)
    from amprl.checkpoint import load_checkpoint

    done = int(load_checkpoint(run_dir / CHECKPOINT)["counters"]["samples"])
    return {**last, "pose_error_m": ev["pose_error_m"], "task_return": ev["task_return"],
            "eval_episode_length": ev["episode_length"], "fall_rate": ev["fall_rate"], "samples": done,
            "run_dir": str(run_dir)}


def _trainable(config: dict) -> None:
    from ray import tune

    trial_id = tune.get_context().get_trial_id()
    run_dir = Path(config["out"]) / "runs" / f"{config['label']}-{trial_id}"
    final = run_trial(config["sets"], run_dir, config["samples"], config["driver"], config["actors"],
                      config["eval_episodes"], report=tune.report)
    tune.report({**final, "done_eval": 1})


# ---------------------------------------------------------------------------------------- the sweep
def run_sweep(sweep: SweepConfig, out: Path, address: str | None = None, resume: bool = False, echo=print) -> list[dict]:
    """Run (or continue) the sweep; returns one row per trial (its point, final metrics, run folder)."""
    if not address:  # a private one-node Ray for this sweep, on loopback (shared/STACK.md: a local head needs these)
        os.environ.setdefault("RAY_AUTH_MODE", "disabled")  # (read when ray is imported)
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    import ray
    from ray import tune

    out = Path(out).resolve()
    exp = out / sweep.name
    if resume and not exp.exists():
        raise AmprlError(f"--resume: no sweep '{sweep.name}' in {out} to continue")
    if not resume and exp.exists():
        raise AmprlError(f"{exp} already holds a sweep '{sweep.name}': --resume it, or choose another --out/name")
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(address="local", include_dashboard=False, log_to_driver=False, _node_ip_address="127.0.0.1")
    try:
        points = [(p, r) for p in sweep.points() for r in range(sweep.repeats)]
        labels = [("-".join(f"{k.split('.')[-1]}={_short(v)}" for k, v in p.items()) or "base") + f"-r{r}"
                  for p, r in points]
        space = {"choice": tune.grid_search(list(range(len(points))))}
        fixed = {"out": str(out / sweep.name), "samples": sweep.samples, "driver": sweep.driver, "actors": sweep.actors,
                 "eval_episodes": sweep.eval_episodes, "points": [sweep.overrides(p, r) for p, r in points],
                 "labels": labels}
        trainable = tune.with_resources(_grid_trainable, {"cpu": sweep.cpus_per_trial, "gpu": sweep.gpus_per_trial})
        if resume:
            tuner = tune.Tuner.restore(str(exp), trainable=trainable, resume_unfinished=True, resume_errored=True)
        else:
            tuner = tune.Tuner(trainable, param_space={**fixed, **space},
                               tune_config=tune.TuneConfig(max_concurrent_trials=sweep.max_concurrent),
                               run_config=tune.RunConfig(name=sweep.name, storage_path=str(out), verbose=0))
        results = tuner.fit()
        rows = []
        for res in results:
            m = res.metrics or {}
            cfg = res.config or {}
            i = cfg.get("choice")
            rows.append({"trial": (labels[i] if i is not None else "?"), **{k: m.get(k) for k in REPORTED},
                         "samples": m.get("samples"), "run_dir": m.get("run_dir"),
                         "error": str(res.error).splitlines()[0] if res.error else None})
        return rows
    finally:
        ray.shutdown()


def _grid_trainable(config: dict) -> None:
    i = config["choice"]
    _trainable({**config, "sets": config["points"][i], "label": config["labels"][i]})


def _short(v) -> str:
    s = json.dumps(v).strip('"')
    return s if len(s) <= 24 else s[:21] + "..."


def best_row(rows: list[dict], metric: str, direction: str) -> dict | None:
    done = [r for r in rows if r.get(metric) is not None and not r.get("error")]
    if not done:
        return None
    return (min if direction == "min" else max)(done, key=lambda r: r[metric])
