"""``amprl eval | render | plot | export``: what to do with a trained run folder."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from amprl.cli.outputs import FORCE_HELP, check_output_file, plot_formats
from amprl.errors import AmprlError
from amprl.run_folder import run_config_path


def eval_cmd(
    run: Path = typer.Argument(..., help="Run folder (holds config.yaml and checkpoint.pt)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (episode_length, fall_rate, task_return, style_reward, pose_error_m, "
                                 "pose_error_horizon_m, pose_error_heading_free_m, horizon_steps, episode_steps, nearest_pose_m, "
                                 "still_task_return)."),
    episodes: int = typer.Option(16, help="Number of evaluation episodes."),
    steps: int = typer.Option(None, help="Episode time limit in control steps (default: the run's; the paper uses 20 s = 600)."),
    seed: int = typer.Option(1234, help="Seed for the reference-state starts."),
    horizon: int = typer.Option(60, help="Control steps of pose_error_horizon_m: the pose error over this fixed "
                                "window of every episode, falls included (60 = 2 s)."),
):
    """Deterministic rollouts: episode length, fall rate, task return, style reward, DTW pose error."""
    run_config_path(run)
    if episodes < 1:
        raise AmprlError(f"--episodes must be >= 1, got {episodes}")
    if steps is not None and steps < 1:
        raise AmprlError(f"--steps must be >= 1, got {steps}")
    if horizon < 1:
        raise AmprlError(f"--horizon must be >= 1, got {horizon}")
    from amprl.eval import evaluate  # (torch, MuJoCo: seconds; the mistakes above are said before)

    res = evaluate(run, episodes=episodes, max_steps=steps, seed=seed, horizon=horizon)
    if as_json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:26s} {v:.4f}")


def render_cmd(
    run: Path = typer.Argument(..., help="Run folder."),
    out: Path = typer.Option(..., "-o", "--out", help="Output video (.mp4)."),
    steps: int = typer.Option(300, help="Control steps to film (30 per second)."),
    ghost: bool = typer.Option(None, "--ghost/--no-ghost", help="Show the reference clip as a translucent ghost (default: on for style runs)."),
    width: int = typer.Option(640, help="Video width in pixels."),
    height: int = typer.Option(360, help="Video height in pixels."),
    seed: int = typer.Option(0, help="Seed of the reference start."),
    still: Path = typer.Option(None, "--still", help="Also save one frame as PNG (the middle one, or --still-step)."),
    still_step: int = typer.Option(None, "--still-step", min=0, help="Control step of the --still frame."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Film the trained character with a tracking camera (offscreen, MUJOCO_GL=egl); the task's goal is
    drawn (heading: an arrow, location: a disc; strike, dribble and obstacles show their objects)."""
    run_config_path(run)
    check_output_file(out, "-o", (".mp4",), force)
    if still is not None:
        check_output_file(still, "--still", (".png",), force)
    for name, v in (("--steps", steps), ("--width", width), ("--height", height)):
        if v < 1:
            raise AmprlError(f"{name} must be >= 1, got {v}")
    from amprl.render_run import render_run

    render_run(run, out, steps=steps, ghost=ghost, width=width, height=height, seed=seed, still=still,
               still_step=still_step)
    print(f"wrote {out}" + (f" and {still}" if still is not None else ""))


def plot_cmd(
    run: Path = typer.Argument(..., help="Run folder."),
    out: Path = typer.Option(..., "-o", "--out", help="Output image (.png, .pdf, .svg, …; overwritten if it exists)."),
):
    """Learning curves: style reward, task reward, episode length, discriminator accuracy."""
    from amprl.plot import plot_run

    check_output_file(out, "-o", plot_formats(), force=True)

    print(f"wrote {plot_run(run, out)}")


def export_cmd(
    run: Path = typer.Argument(..., help="Run folder."),
    onnx: Path = typer.Option(..., "--onnx", help="Output ONNX file (policy with its observation normaliser baked in)."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Export the policy to ONNX and check it against torch with onnxruntime."""
    run_config_path(run)
    check_output_file(onnx, "--onnx", (".onnx",), force)
    from amprl.export import check_onnx, export_onnx

    path, obs_dim, action_dim = export_onnx(run, onnx)
    err = check_onnx(run, path)
    print(f"wrote {path} (input obs [batch, {obs_dim}] float32 → action [batch, {action_dim}]); onnxruntime vs torch "
          f"max error {err:.2e}")
