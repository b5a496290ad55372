"""``amprl sweep``: a hyper-parameter / motion sweep on Ray Tune (amprl.sweep)."""

from __future__ import annotations

import json
from pathlib import Path

import typer


def sweep_cmd(
    sweep_file: Path = typer.Argument(..., help="Sweep YAML: name, samples, metric, base overrides, grid (README: sweeps)."),
    out: Path = typer.Option(Path("runs/sweeps"), "--out", "-o", help="Folder of the sweep (Ray Tune state + every trial's run folder)."),
    address: str = typer.Option(None, "--address", envvar="RAY_ADDRESS", help="An existing Ray cluster (ray://host:10001 or host:6379); default: a private local Ray."),
    resume: bool = typer.Option(False, "--resume", help="Continue the sweep in --out: finished trials are kept, unfinished ones continue from their checkpoints."),
):
    """Train every trial of SWEEP_FILE (Ray Tune), then print the results table and the best run folder."""
    from rich.console import Console
    from rich.table import Table

    from amprl.sweep import REPORTED, best_row, load_sweep, run_sweep

    sweep = load_sweep(sweep_file)
    console = Console(width=None if Console().is_terminal else 160)
    n = len(sweep.points()) * sweep.repeats
    console.print(f"sweep {sweep.name}: {n} trials × {sweep.samples:,} samples ({sweep.driver}), "
                  f"ranked by {sweep.metric} ({sweep.direction}); folder {out / sweep.name}")
    rows = run_sweep(sweep, out, address=address, resume=resume)
    table = Table(title=f"sweep {sweep.name}")
    heads = {"style_reward": "style", "task_reward": "task", "episode_length": "ep.len", "pose_error_m": "pose err (m)",
             "eval_episode_length": "eval ep.len", "fall_rate": "fall", "task_return": "task return"}
    for col in ("trial", *REPORTED, "samples"):
        table.add_column(heads.get(col, col), justify="left" if col == "trial" else "right", no_wrap=col == "trial")
    fmt = lambda v: "—" if v is None else (f"{v:,}" if isinstance(v, int) else f"{v:.4g}")  # noqa: E731
    for r in sorted(rows, key=lambda r: r["trial"]):
        table.add_row(r["trial"], *[fmt(r.get(k)) for k in REPORTED], fmt(r.get("samples")))
    console.print(table)
    failed = [r for r in rows if r.get("error")]
    for r in failed:
        console.print(f"[red]trial {r['trial']} failed: {r['error']}[/red]")
    best = best_row(rows, sweep.metric, sweep.direction)
    if best is not None:
        console.print(f"best: {best['trial']}  {sweep.metric} {best[sweep.metric]:.4g}  run folder {best['run_dir']}")
    (out / sweep.name / "results.json").write_text(json.dumps(rows, indent=1))
    console.print(f"results: {out / sweep.name / 'results.json'}")
    unfinished = [r for r in rows if not r.get("error") and r.get("pose_error_m") is None]
    if unfinished:
        console.print(f"interrupted: {len(unfinished)} trial(s) unfinished; continue with: amprl sweep {sweep_file} "
                      f"--out {out} --resume")
        raise typer.Exit(130)
    if failed:
        raise typer.Exit(1)
