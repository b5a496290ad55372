"""``amprl train``: the embedded trainer's command line."""

from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path

import typer

from amprl.errors import AmprlError
from amprl.recipes import recipe_names

RECIPES = ", ".join(recipe_names())  # (listed in --help)


def train(
    motion: list[str] = typer.Option(None, "--motion", "-m", help="Clip files, folders or names (builtin:walk, deepmimic:walk); repeatable. Default: builtin:walk."),
    task: str = typer.Option(None, "--task", "-t", help="style, heading, location, dribble, strike, obstacles, or track (motion tracking, the paper's baseline) (default: style)."),
    out: Path = typer.Option(None, "--out", "-o", help="Run folder (default: runs/<task>-<time>)."),
    max_samples: int = typer.Option(None, "--max-samples", help="Stop cleanly after this many env steps (checkpoint written)."),
    config: Path = typer.Option(None, "--config", "-c", help="YAML file of config overrides (sections env, task, motion, ppo, amp, train), or a shipped recipe: " + RECIPES + " (docs/recipes.md)."),
    overrides: list[str] = typer.Option(None, "--set", help="One config override, e.g. --set env.num_envs=32; repeatable. On --resume only some keys may change (README: run folders)."),
    seed: int = typer.Option(None, help="Random seed, >= 0 (default: train.seed = 0)."),
    resume: Path = typer.Option(None, "--resume", help="Continue the run in this folder exactly where its checkpoint left off."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace the run already in --out (its checkpoint, metrics and TensorBoard events) with a new one."),
    metrics_port: int = typer.Option(None, "--metrics-port", envvar="AMPRL_METRICS_PORT", min=0, max=65535, help="Serve Prometheus metrics on this port while training (0: any free port; default: none)."),
    metrics_host: str = typer.Option("127.0.0.1", "--metrics-host", help="Interface the metrics server binds to."),
    device: str = typer.Option("cpu", "--device", envvar="AMPRL_DEVICE", help="Device of the policy, value and D "
                               "updates: cpu or cuda (the env and its policy copy stay on the host)."),
):
    """Train a character with AMP in one process (no servers): rollouts → style reward → PPO + D."""
    from amprl.cli.outputs import check_device, run_flag_overrides
    from amprl.cli.progress import TrainProgress
    from amprl.config import Config
    from amprl.run_folder import MetricsLogger, check_new_run_folder, run_config_path
    from amprl.run_loop import run_training

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # (mujoco imports PyOpenGL, which says INFO lines)
    check_device(device)
    sets = run_flag_overrides(overrides, motion, task, seed, max_samples)
    if resume is not None:
        if motion or task or config or out or overwrite or seed is not None:
            raise AmprlError("--resume continues a run with its saved config; only --set and --max-samples may go with it")
        run_dir = resume
        run_config_path(run_dir)
    else:
        cfg = Config.load(config, sets)
        run_dir = out or Path("runs") / f"{cfg.task.name}-{time.strftime('%Y%m%d-%H%M%S')}"
        check_new_run_folder(run_dir, overwrite)  # (start_run checks again; here it comes before torch is imported)
    from amprl.train import new_run, resumed_run  # (torch, MuJoCo: seconds; the mistakes above are said before)

    opened = resumed_run(resume, sets, device) if resume is not None else new_run(cfg, run_dir, overwrite, device)
    with contextlib.ExitStack() as stack:
        got = stack.enter_context(opened)
        trainer, changes = got if isinstance(got, tuple) else (got, {})
        cfg = trainer.cfg
        print(f"run folder: {run_dir}  (task {cfg.task.name}, clips {', '.join(cfg.motion.clips)}, "
              f"{cfg.env.num_envs} envs, {cfg.train.max_samples:,} samples)", flush=True)
        print(trainer.describe(), flush=True)
        if resume is not None:
            print(f"resumed at iteration {trainer.iteration}, {trainer.samples:,} samples (incarnation {trainer.incarnation})",
                  flush=True)
            for k, (old, new) in changes.items():
                print(f"  changed {k}: {old!r} → {new!r}", flush=True)
        telemetry = None
        if metrics_port is not None:
            from amprl.telemetry import Telemetry

            telemetry = Telemetry("trainer", run_dir.resolve().name)
            print(f"metrics: http://{telemetry.serve(metrics_port, metrics_host)}/metrics", flush=True)
        logger = MetricsLogger(run_dir, resume_samples=trainer.samples if resume is not None else None)
        progress = TrainProgress(trainer.samples)
        try:
            reason = run_training(trainer, cfg.train.max_samples, logger, progress, telemetry)
        finally:
            progress.close()
            logger.close()
    _say_where(run_dir, reason, trainer)


def _say_where(run_dir: Path, reason: str, trainer) -> None:
    """The last lines of a run: how it ended and where its outputs went."""
    from amprl.run_folder import CHECKPOINT, CONFIG, HISTORY, METRICS, TB

    print(f"{'done' if reason == 'max_samples' else f'stopped ({reason})'}: {trainer.samples:,} samples, "
          f"{trainer.iteration} iterations", flush=True)
    print(f"  checkpoint   {run_dir / CHECKPOINT}\n  config       {run_dir / CONFIG}\n"
          f"  metrics      {run_dir / METRICS}\n  history      {run_dir / HISTORY}\n"
          f"  tensorboard  {run_dir / TB}  (tensorboard --logdir {run_dir / TB})")
    if reason != "max_samples":
        print(f"  continue with: amprl train --resume {run_dir}")
