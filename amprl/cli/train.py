"""``amprl train``: the embedded trainer's command line."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import typer

from amprl.errors import AmprlError


def train(
    motion: list[str] = typer.Option(None, "--motion", "-m", help="Clip files, folders or names (builtin:walk, deepmimic:walk); repeatable. Default: builtin:walk."),
    task: str = typer.Option(None, "--task", "-t", help="style, heading, location, dribble, strike or obstacles (default: style)."),
    out: Path = typer.Option(None, "--out", "-o", help="Run folder (default: runs/<task>-<time>)."),
    max_samples: int = typer.Option(None, "--max-samples", help="Stop cleanly after this many env steps (checkpoint written)."),
    config: Path = typer.Option(None, "--config", "-c", help="YAML file of config overrides (sections env, task, motion, ppo, amp, train)."),
    overrides: list[str] = typer.Option(None, "--set", help="One config override, e.g. --set env.num_envs=32; repeatable."),
    seed: int = typer.Option(None, help="Random seed (default: train.seed = 0)."),
    resume: Path = typer.Option(None, "--resume", help="Continue the run in this folder exactly where its checkpoint left off."),
):
    """Train a character with AMP in one process (no servers): rollouts → style reward → PPO + D."""
    from amprl.cli.progress import TrainProgress
    from amprl.config import Config
    from amprl.train import CHECKPOINT, MetricsLogger, resume_run, run_training, start_run

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    sets = list(overrides or [])
    if motion:
        sets.append("motion.clips=" + repr(list(motion)).replace("'", '"'))
    if task:
        sets.append(f"task.name={task}")
    if seed is not None:
        sets.append(f"train.seed={seed}")
    if max_samples is not None:
        if max_samples <= 0:
            raise AmprlError(f"--max-samples must be positive, got {max_samples}")
        sets.append(f"train.max_samples={max_samples}")
    if resume is not None:
        if motion or task or config:
            raise AmprlError("--resume continues a run with its saved config; use --set or --max-samples to change it")
        trainer = resume_run(resume, sets)
        run_dir = resume
    else:
        cfg = Config.load(config, sets)
        run_dir = out or Path("runs") / f"{cfg.task.name}-{time.strftime('%Y%m%d-%H%M%S')}"
        if (run_dir / CHECKPOINT).exists():
            raise AmprlError(f"{run_dir} already holds a run; pass --resume {run_dir} to continue it, or another --out")
        trainer = start_run(cfg, run_dir)
    cfg = trainer.cfg
    print(f"run folder: {run_dir}  (task {cfg.task.name}, clips {', '.join(cfg.motion.clips)}, "
          f"{cfg.env.num_envs} envs, {cfg.train.max_samples:,} samples)", flush=True)
    logger = MetricsLogger(run_dir)
    progress = TrainProgress(trainer.samples)
    try:
        reason = run_training(trainer, cfg.train.max_samples, logger, progress)
    finally:
        progress.close()
        logger.close()
    print(f"{'stopped (Ctrl-C)' if reason == 'interrupted' else 'done'}: {trainer.samples:,} samples, "
          f"{trainer.iteration} iterations", flush=True)
    print(f"  checkpoint   {run_dir / CHECKPOINT}\n  config       {run_dir / 'config.yaml'}\n"
          f"  metrics      {run_dir / 'metrics.jsonl'}\n  tensorboard  {run_dir / 'tb'}  (tensorboard --logdir {run_dir / 'tb'})")
    if reason == "interrupted":
        print(f"  continue with: amprl train --resume {run_dir}")
