"""Task benchmark (paper Table 1): each task trained on the paper's dataset for it, evaluated every
1M samples and next to the untrained policy, with a style measure beside the task return.

    python bench/task_suite.py [--runs heading-locomotion strike-punch ...] [--seeds 0 1]
                               [--samples N] [--jobs 2] [--cores 0 1] [--episodes 32]
                               [--out bench/results/tasks] [--set KEY=VALUE ...] [--eval-steps N] [--report]

* a run is a task on a dataset (:data:`RUNS`: the paper's tasks, budgets and seeds); ``style-*`` runs
  train the style reward alone on a task's clips, the baseline of its style measure;
* per run and seed: `amprl train --task T --motion …` in ``OUT/<run>-seed<S>`` in 1M-sample pieces
  (each resumes the last), `amprl eval` (``--episodes`` episodes, fixed seeds) after each piece, and the
  untrained policy evaluated the same way; a stopped suite continues where it was;
* ``--samples``: one budget for every run instead of its own (the 3M ablations on heading);
  ``--set``: overrides for every run (the ablation), written into the summary;
* writes ``OUT/tasks.json`` and ``OUT/table.md`` (``*.partial.*`` while runs are short of their
  budget) and prints the table; ``--frames PNG``: one rendered frame of each run's latest policy (the
  untrained one where a run has not started; ``--frames-from DIR …``: other suite folders searched after OUT), its
  goal drawn, in one picture.

Columns: normalised task return (Σ r_G / time limit, in [0, 1]; mean ± std over seeds) untrained →
trained, falls, episode length, the style measure ``nearest_pose_m`` (each simulated pose against the
nearest frame of the dataset, heading frame; :mod:`amprl.eval`) and its ratio to the style-only run
on the same clips at the same samples, the eval style reward (the run's own D), D's unseen-batch
accuracy, the paper's return and our goal.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.append(str(Path(__file__).resolve().parent))  # (after the packages: bench/cluster.py must not hide cluster/)
from learning_suite import REPO, Cores, evaluate, fresh_run, samples_of, train_in_pieces  # noqa: E402

FIXTURES = Path(os.environ.get("AMPRL_FIXTURES", REPO.parent / "shared" / "fixtures"))
DM, MORE, POSELIB = "deepmimic/motions/humanoid3d_", "deepmimic/more_motions/humanoid3d_", "amp_humanoid/motions/amp_humanoid_"
# the paper's datasets (Table 2) as far as the fixtures hold them (fixtures README §5.1)
DATASETS = {
    "locomotion": [f"{DM}walk.txt", f"{DM}jog.txt", f"{DM}run.txt", f"{POSELIB}walk.npy", f"{POSELIB}run.npy"],
    "walk+punch": [f"{DM}walk.txt", f"{POSELIB}walk.npy", f"{MORE}punch.txt"],
    "zombie": [f"{MORE}zombie_walk.txt"],
    "stealthy": [f"{MORE}stealthy_walk.txt"],
    "run+roll": [f"{DM}run.txt", f"{POSELIB}run.npy", f"{DM}roll.txt"],  # the paper adds a leap clip we lack
}
SLOW_STYLE = ["task.speed_min=1", "task.speed_max=1"]  # Zombie and Stealthy: v* = 1 m/s [paper §7]


@dataclass(frozen=True)
class Spec:
    task: str
    dataset: str
    samples: int
    seeds: tuple[int, ...] = (0,)
    paper: float | None = None  # normalised return, Table 1 (3 seeds, 100M+ samples)
    goal: float | None = None  # the return we aim for at the budget
    sets: tuple[str, ...] = field(default_factory=tuple)


M = 1_000_000
RUNS = {
    "heading-locomotion": Spec("heading", "locomotion", 10 * M, (0, 1), 0.90, 0.60),
    "strike-punch": Spec("strike", "walk+punch", 10 * M, (0,), 0.73, 0.40),
    "heading-zombie": Spec("heading", "zombie", 5 * M, (0,), 0.94, 0.50, tuple(SLOW_STYLE)),
    "location-locomotion": Spec("location", "locomotion", 5 * M, (0,), 0.63, 0.35),
    "dribble-locomotion": Spec("dribble", "locomotion", 5 * M, (0,), 0.78, 0.25),
    "obstacles-runroll": Spec("obstacles", "run+roll", 5 * M, (0,), 0.27, 0.15),
    "heading-stealthy": Spec("heading", "stealthy", 5 * M, (0,), 0.89, None, tuple(SLOW_STYLE)),
    # the style measure's baselines: the style reward alone on each dataset
    "style-locomotion": Spec("style", "locomotion", 10 * M),
    "style-walk+punch": Spec("style", "walk+punch", 10 * M),
    "style-zombie": Spec("style", "zombie", 5 * M),
    "style-run+roll": Spec("style", "run+roll", 5 * M),
}
DEFAULT_RUNS = [k for k in RUNS if k != "heading-stealthy"]


def clip_args(dataset: str) -> list[str]:
    paths = [FIXTURES / c for c in DATASETS[dataset]]
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        raise SystemExit(f"dataset {dataset}: fixture clips missing: {', '.join(missing)} (set AMPRL_FIXTURES)")
    return [x for p in paths for x in ("--motion", str(p))]


def budget(spec: Spec, a) -> int:
    return a.samples or spec.samples


def run_one(name: str, seed: int, a, cores: queue.Queue) -> dict | None:
    core = cores.get()
    try:
        return _run_one(name, seed, a, core)
    finally:
        cores.put(core)


def untrained_run(name: str, seed: int, a) -> Path:
    """``OUT/<run>-seed<S>-untrained``: the run's config, saved before its first iteration."""
    spec, clips = RUNS[name], clip_args(RUNS[name].dataset)
    paths = json.dumps([clips[i + 1] for i in range(0, len(clips), 2)])
    return fresh_run(Path(a.out) / f"{name}-seed{seed}-untrained",
                     [f"task.name={spec.task}", f"motion.clips={paths}", *spec.sets, *a.set, f"train.seed={seed}"])


def _run_one(name: str, seed: int, a, core: Cores) -> dict | None:
    spec, out = RUNS[name], Path(a.out)
    tag = f"{name}-seed{seed}"
    log, run, curve_file = out / f"{tag}.log", out / tag, out / f"{tag}.curve.json"
    if a.report and not curve_file.exists():
        return None
    sets = [*spec.sets, *a.set, f"train.seed={seed}"]
    before = evaluate(untrained_run(name, seed, a), a.episodes, core, log, a.eval_steps)
    n = budget(spec, a)
    targets = [min(n, k * a.every) for k in range(1, -(-n // a.every) + 1)]
    first = ["--task", spec.task, *clip_args(spec.dataset), *[x for s in sets for x in ("--set", s)]]
    curve = train_in_pieces(run, targets, first, a.episodes, core, log, curve_file, a.report, a.eval_steps)
    return {"run": name, "seed": seed, "task": spec.task, "dataset": spec.dataset, "budget": n,
            "untrained": before, "curve": curve}


# a return within this of the at-rest one (amprl eval's still_task_return) is not counted as the task learned
STILL_MARGIN = 0.02
KEYS = ("task_return", "fall_rate", "episode_length", "nearest_pose_m", "style_reward", "unseen_policy_accuracy")


def summarise(results: list[dict]) -> list[dict]:
    """Per run and eval point reached by every seed: mean and std over seeds of :data:`KEYS`, and the
    style measure's ratio to the style-only run on the same dataset at the same point."""
    out = []
    for name in dict.fromkeys(r["run"] for r in results):
        runs = [r for r in results if r["run"] == name]
        targets = sorted(set.intersection(*({p["target"] for p in r["curve"]} for r in runs)))
        points = []
        for t in targets:
            ps = [next(p for p in r["curve"] if p["target"] == t) for r in runs]
            points.append({"target": t, **{k: {"mean": float(np.mean(v)), "std": float(np.std(v))} for k in KEYS
                                             if (v := [p[k] for p in ps if p.get(k) is not None])}})
        untrained = {k: float(np.mean([r["untrained"][k] for r in runs])) for k in (*KEYS[:4], "still_task_return")
                     if all(k in r["untrained"] for r in runs)}  # (still: evaluations from before it was measured lack it)
        out.append({"run": name, **{k: runs[0][k] for k in ("task", "dataset", "budget")},
                    "seeds": [r["seed"] for r in runs], "untrained": untrained, "points": points})
    style = {s["dataset"]: {p["target"]: p["nearest_pose_m"]["mean"] for p in s["points"]}
             for s in out if s["task"] == "style"}
    for s in out:
        for p in s["points"]:
            ref = style.get(s["dataset"], {}).get(p["target"])
            if s["task"] != "style" and ref:
                p["style_ratio"] = p["nearest_pose_m"]["mean"] / ref
    return out


def table(summary: list[dict]) -> str:
    lines = ["| run | seeds | samples | task return untrained → trained | at rest | falls | episode length | nearest pose "
             "(m) untrained → trained | ÷ style-only | eval style reward | D unseen acc. | paper | goal |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        spec = RUNS[s["run"]]
        for p in s["points"]:
            f = lambda k, d=3: f"{p[k]['mean']:.{d}f}" + (f" ± {p[k]['std']:.{d}f}" if len(s["seeds"]) > 1 else "") \
                if k in p else "—"  # noqa: E731
            u = s["untrained"]
            final = p["target"] >= spec.samples  # the goal is set at the run's own budget (a --samples run: not yet)
            still = u.get("still_task_return")
            ret = p["task_return"]["mean"]
            met = "" if spec.goal is None or spec.task == "style" else (
                (f"missed ({spec.goal:.2f})" if ret < spec.goal else
                 f"≥ {spec.goal:.2f}, but no more than at rest" if still is not None and ret <= still + STILL_MARGIN
                 else "met") if final else f"{spec.goal:.2f} at {spec.samples / M:g}M")
            rest = "—" if still is None or spec.task == "style" else f"{still:.3f}"
            ratio = f"{p['style_ratio']:.2f}" if "style_ratio" in p else "—"
            paper = "—" if spec.paper is None or spec.task == "style" else f"{spec.paper:.2f}"
            lines.append(
                f"| {s['run']} | {len(s['seeds'])} | {p['target'] / M:g}M | {u['task_return']:.3f} → {f('task_return')} | "
                f"{rest} | "
                f"{f('fall_rate', 2)} | {f('episode_length', 0)} | {u['nearest_pose_m']:.3f} → {f('nearest_pose_m')} | "
                f"{ratio} | {f('style_reward')} | {f('unseen_policy_accuracy', 2)} | {paper} | {met or '—'} |")
    return "\n".join(lines)


def frames(a, path: Path) -> None:
    """``amprl render --still`` of each run's newest checkpoint, 1.5 s into an episode, side by side."""
    import imageio.v2 as imageio
    from PIL import Image, ImageDraw

    out, tiles = Path(a.out), []
    for name in a.runs:
        seed = (a.seeds or RUNS[name].seeds)[0]
        found = [d / f"{name}-seed{seed}" for d in [out, *a.frames_from] if (d / f"{name}-seed{seed}" / "checkpoint.pt").exists()]
        run = found[0] if found else untrained_run(name, seed, a)
        still = out / "frames" / f"{name}.png"
        still.parent.mkdir(exist_ok=True)
        subprocess.run([sys.executable, "-m", "amprl.cli.main", "render", str(run), "-o", str(still.with_suffix(".mp4")),
                        "--steps", "45", "--still", str(still), "--still-step", "45", "--width", "480", "--height", "272",
                        "--force"], check=True, capture_output=True)
        tile = Image.fromarray(imageio.imread(still))
        n = samples_of(run)
        ImageDraw.Draw(tile).text((8, 6), f"{name}, " + (f"{n / M:.1f}M samples" if n else "untrained"),
                                  fill=(255, 255, 255))
        tiles.append(tile)
    cols = min(3, len(tiles))
    rows = -(-len(tiles) // cols)
    sheet = Image.new("RGB", (480 * cols, 272 * rows))
    for k, t in enumerate(tiles):
        sheet.paste(t, (480 * (k % cols), 272 * (k // cols)))
    sheet.save(path)
    print(f"wrote {path}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", nargs="+", default=DEFAULT_RUNS, choices=list(RUNS), help="task-on-dataset runs")
    ap.add_argument("--seeds", type=int, nargs="+", help="train.seed of each run (default: each run's own, RUNS)")
    ap.add_argument("--samples", type=int, help="one sample budget for every run (default: each run's own)")
    ap.add_argument("--every", type=int, default=M, help="samples between evaluations")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="runs trained at once (one core each)")
    ap.add_argument("--cores", type=int, nargs="+", help="the cores to run on (default: the first --jobs allowed)")
    ap.add_argument("--episodes", type=int, default=32, help="amprl eval episodes per evaluation")
    ap.add_argument("--eval-steps", type=int, help="evaluation episodes' time limit in control steps (default: the "
                    "run's env.episode_steps; the authors' code ends task episodes at 20 s = 600)")
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "tasks"))
    ap.add_argument("--set", action="append", default=[], help="config override for every run (KEY=VALUE)")
    ap.add_argument("--report", action="store_true", help="train nothing: the table of what OUT holds")
    ap.add_argument("--frames", type=Path, help="train nothing: render one frame per run into this PNG")
    ap.add_argument("--frames-from", type=Path, nargs="+", default=[], metavar="DIR",
                    help="with --frames: other suite folders to take a run's policy from when OUT has none")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.frames:
        frames(a, a.frames)
        return 0
    allowed = sorted(os.sched_getaffinity(0))
    if a.cores and not set(a.cores) <= set(allowed):
        ap.error(f"--cores {a.cores}: this process may use only {allowed}")
    cores: queue.Queue = queue.Queue()
    for c in (a.cores or allowed)[: a.jobs]:
        cores.put((c,))
    jobs = [(n, s) for n in a.runs for s in (a.seeds or RUNS[n].seeds)]
    with ThreadPoolExecutor(a.jobs) as pool:
        results = [r for r in pool.map(lambda j: run_one(*j, a, cores), jobs) if r is not None]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout.strip()
    summary = summarise(results) if results else []
    short = len(results) < len(jobs) or any(r["curve"][-1]["target"] < r["budget"] for r in results if r["curve"])
    tag = ".partial" if short else ""
    doc = {"sets": a.set, "eval_steps": a.eval_steps, "commit": commit, "command": " ".join(sys.argv), "summary": summary, "results": results}
    (out / f"tasks{tag}.json").write_text(json.dumps(doc, indent=1))
    md = table(summary)
    if a.eval_steps:
        md = f"Evaluation episodes' time limit: {a.eval_steps} control steps (--eval-steps).\n\n{md}"
    (out / f"table{tag}.md").write_text(md + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
