"""Learning benchmark: a config trained on each fixture clip for a fixed sample budget, over seeds, evaluated
along the way and next to the untrained policy on the same clip.

    python bench/learning_suite.py [--samples 1462272] [--clips walk jog run spinkick backflip roll]
                                   [--seeds 0 1 2] [--jobs 2] [--points 4] [--out bench/results/suite]
                                   [--set KEY=VALUE ...]

* per clip: `amprl train` in `OUT/<clip>` in ``--points`` pieces (each piece resumes the last with
  ``--resume --max-samples``), `amprl eval` after each piece (the pose-error-vs-samples curve), and
  the untrained policy (a run saved before its first iteration) evaluated the same way;
* runs go in parallel, ``--jobs`` at a time, each pinned to one core with one torch thread
  (the result does not depend on wall-clock speed: the budget is in samples); ``--threads 2`` gives each run two
  cores and two torch threads, without the overlap (the same algorithm as a one-core run, ~1.35× its samples/s
  where D's steps dominate: docs/performance.md), for a run too long for one core in a session;
* a stopped suite continues where it was (pieces already trained are not redone; a clip whose curve holds
  every point is not retrained, even when its run folder is gone);
* ``--seeds``: each clip once per seed (``OUT/<clip>-seed<S>``), and the mean ± spread over seeds at
  each point (a difference is called only when it exceeds that spread);
* the protocol: 32 deterministic episodes of up to 20 s (600 control steps) from fixed evaluation seeds, as the
  paper's Table 3; the commit and package versions stamp every table;
* ``--config deepmimic`` (or a YAML): every run starts from that config, ``--set`` on top; the dog's clips
  (trot pace canter spin) train the converted dog3d;
* run folders live in ``$AMPRL_RUNS`` (default ``~/.local/state/amprl/runs``), outside the work tree;
* writes ``OUT/<run>.curve.json`` (each point as it arrives) and ``OUT/<run>.untrained.json`` (commit both), then
  ``OUT/suite.json``, ``OUT/table.md`` and ``OUT/pose_error.png`` and prints the table (suites that share an OUT
  rewrite these three: commit the per-run files);
  ``--report`` makes them from what OUT holds (``*.partial.*`` while clips are short of the budget),
  ``--report --refresh-last`` first evaluates each clip's last point again with this ``amprl eval``.

Columns: episode length, fall rate, DTW pose error against the clip as recorded, the same error over the
first 2 s of every episode with the frames after a fall included (``pose_error_horizon_m``: policies that fall at different times compared
over one window), eval style reward, D accuracy on reference and
on policy samples from its replay and on the unseen batch it scores (means of the last 10 training
iterations), the clip's worst joint-limit violation.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from suite_report import over_seeds, plot, seed_table, table  # (bench/: this script's folder)

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
CLI = [sys.executable, "-m", "amprl.cli.main"]
CLIPS = ["walk", "jog", "run", "spinkick", "backflip", "roll"]
DOG_CLIPS = ["trot", "pace", "canter", "spin"]  # the paper's dog (DeepMimic's dog3d, converted: docs/characters.md)


def fixtures_root() -> Path:
    return Path(os.environ.get("AMPRL_FIXTURES", REPO.parent / "shared" / "fixtures"))


def fixture(clip: str) -> Path:
    if clip in DOG_CLIPS:
        return fixtures_root() / "deepmimic_dog3d" / "motions" / f"dog3d_{clip}.txt"
    return fixtures_root() / "deepmimic" / "motions" / f"humanoid3d_{clip}.txt"


def character_of(clip: str, runs: Path) -> str:
    """``humanoid``, or for a dog clip the converted dog (written beside the run folders, outside the tree, once, or
    again when its mapping predates a field this converter writes: the same MJCF, a mapping with more in it)."""
    if clip not in DOG_CLIPS:
        return "humanoid"
    from amprl.character.deepmimic_file import load_character_file
    from amprl.character.deepmimic_mjcf import write_character

    out = runs.parent / "characters" / "dog3d.xml"
    side = out.with_name("dog3d.mapping.json")
    if not side.exists() or "diff_weight" not in json.loads(side.read_text())["root"]:  # (before the tracking weights)
        src = fixtures_root() / "deepmimic_dog3d"
        write_character(load_character_file(src / "characters" / "dog3d.txt", src / "controllers" / "dog3d_rot_ctrl.txt"),
                        out)
    return str(out)


Cores = tuple[int, ...] | None  # the cores a run's processes are pinned to (one or a group), or None: anywhere


def cpu_set(core: Cores) -> set[int] | None:
    return set(core) if core else None


def cli(args: list[str], core: Cores, log: Path) -> str:
    cpus = cpu_set(core)
    threads = str(len(cpus) if cpus else 1)
    env = {**os.environ, "OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}
    pin = (lambda: os.sched_setaffinity(0, cpus)) if cpus else None
    with open(log, "a") as f:
        r = subprocess.run([*CLI, *args], env=env, preexec_fn=pin, stdout=subprocess.PIPE, stderr=f, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"amprl {' '.join(args[:3])} … failed ({r.returncode}); see {log}")
    return r.stdout


def evaluate(run: Path, episodes: int, core: Cores, log: Path, steps: int | None = None) -> dict:
    """``steps``: the episodes' time limit (default: the run's)."""
    limit = ["--steps", str(steps)] if steps else []  # (0 / None: the run's own limit)
    return json.loads(cli(["eval", str(run), "--json", "--episodes", str(episodes), *limit], core, log))


def fresh_run(run: Path, overrides: list[str], config: str | None = None) -> Path:
    """A run folder holding the freshly initialised policy of this config (``config``: a YAML file or a shipped
    recipe under the overrides; saved before any iteration)."""
    from amprl.config import Config
    from amprl.run_folder import CHECKPOINT
    from amprl.train import new_run

    if not (run / CHECKPOINT).exists():
        cfg = Config.load(config, ["train.torch_threads=1", *overrides])
        with new_run(cfg, run, overwrite=run.exists()) as trainer:
            trainer.save()
    return run


def runs_root() -> Path:
    """Where run folders live: ``$AMPRL_RUNS`` (default ``~/.local/state/amprl/runs``), outside the work tree, so a
    suite survives a fresh checkout; only curves and tables go in ``--out``."""
    return Path(os.environ.get("AMPRL_RUNS") or Path.home() / ".local" / "state" / "amprl" / "runs")


def untrained(clip: str, runs: Path, sets: list[str], name: str | None = None, config: str | None = None) -> Path:
    return fresh_run(runs / f"{name or clip}-untrained", [f'motion.clips=["{fixture(clip)}"]', *sets], config)


def samples_of(run: Path) -> int:
    from amprl.checkpoint import load_checkpoint

    return int(load_checkpoint(run / "checkpoint.pt")["counters"]["samples"]) if (run / "checkpoint.pt").exists() else 0


def train_in_pieces(run: Path, targets: list[int], first: list[str], episodes: int, core: Cores, log: Path,
                    curve_file: Path, report: bool = False, eval_steps: int | None = None) -> list[dict]:
    """Train ``run`` to each target in turn (the first piece with the ``amprl train`` arguments ``first``,
    the rest with ``--resume``), evaluating after each; the curve (one point per target) is kept in
    ``curve_file`` after every point, and points already there are not redone. ``report``: train nothing. A run
    pinned to several cores trains with as many torch threads and without the overlap (so that it runs the same
    algorithm as a one-core run; its resumed pieces keep the saved config)."""
    from amprl.provenance import run_hosts

    curve = json.loads(curve_file.read_text()) if curve_file.exists() else []
    if set(targets) <= {p["target"] for p in curve}:  # complete: not retrained, even if its run folder is gone
        report = True
    for target in targets if not report else []:
        if samples_of(run) >= target and any(p["target"] == target for p in curve):
            continue
        if (run / "checkpoint.pt").exists():
            cli(["train", "--resume", str(run), "--max-samples", str(target)], core, log)
        else:
            threads = len(cpu_set(core) or {0})
            cli(["train", *(["--set", "train.overlap=false"] if threads > 1 else []), *first, "--out", str(run),
                 "--overwrite", "--max-samples", str(target), "--set", f"train.torch_threads={threads}"], core, log)
        ev = evaluate(run, episodes, core, log, eval_steps)
        samples = samples_of(run)
        ev["unseen_policy_accuracy"] = unseen_accuracy(training_rows(run, samples))
        ev["host"] = run_hosts(run)  # (precision, CPU and packages of the pieces that trained it)
        curve = sorted([p for p in curve if p["target"] != target] + [{"target": target, "samples": samples, **ev}],
                       key=lambda p: p["target"])  # (in target order: a rerun's file differs only where it differs)
        curve_file.write_text(json.dumps(curve, indent=1))
    return sorted(curve, key=lambda p: p["samples"])


def suite_clip(clip: str, seed: int | None, a, cores: queue.Queue) -> dict:
    core = cores.get()  # one free core (or --threads of them) for this clip's processes
    try:
        return _suite_clip(clip, seed, a, core)
    finally:
        cores.put(core)


def training_rows(run: Path, upto: int) -> list[dict]:
    """The last 10 metrics rows of ``run`` at or before ``upto`` samples (none: the run folder is gone,
    e.g. ``--report`` on a fresh clone, which keeps only the curves)."""
    if not (run / "metrics.jsonl").exists():
        return []
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x.strip()]
    return [r for r in rows if r["samples"] <= upto][-10:]


def unseen_accuracy(rows: list[dict]) -> float | None:
    """D's accuracy on the batch it scores (not yet trained on); rows from before it was logged lack it."""
    return float(np.mean([r["unseen_policy_accuracy"] for r in rows])) if rows and all(
        "unseen_policy_accuracy" in r for r in rows) else None


def _suite_clip(clip: str, seed: int | None, a, core: Cores) -> dict:
    from amprl.cli.motions import inspect_report

    out = Path(a.out)
    name = run_name(clip, seed)
    runs = Path(a.runs) / out.resolve().name if a.runs else out  # (--runs '': the old layout, runs inside OUT)
    runs.mkdir(parents=True, exist_ok=True)
    log = runs / f"{name}.log"
    run = runs / name
    extra = [] if seed is None else [f"train.seed={seed}"]
    character = character_of(clip, runs)
    if character != "humanoid":
        extra.append(f"character.name={character}")
    sets = [x for s in [*a.set, *extra] for x in ("--set", s)]
    curve_file = out / f"{name}.curve.json"
    if a.report and not curve_file.exists():
        return None  # not started
    base = untrained(clip, runs, [*a.set, *extra], name, a.config)
    before = evaluate(base, a.episodes, core, log, a.eval_steps)
    # (kept per run, beside its curve: suites that share an --out rewrite its suite.json and table.md)
    (out / f"{name}.untrained.json").write_text(json.dumps(before, indent=1))
    targets = point_targets(a.samples, a.points)
    recipe = ["--config", a.config] if a.config else []
    curve = train_in_pieces(run, targets, [*recipe, "--motion", str(fixture(clip)), *sets], a.episodes, core, log, curve_file,
                            a.report, a.eval_steps)
    last = curve[-1]
    if a.refresh_last and samples_of(run) == last["samples"]:
        last.update(evaluate(run, a.episodes, core, log, a.eval_steps))  # the run folder holds the last point's weights
        curve_file.write_text(json.dumps(curve, indent=1))
    rows = training_rows(run, curve[-1]["samples"])  # (--report: a piece may be under way)
    violation = inspect_report(str(fixture(clip)), character)["joint_limit_violations_deg"]
    return {"clip": clip, "seed": seed, "budget": a.samples, "untrained": before, "trained": curve[-1], "curve": curve,
            "disc_ref_accuracy": float(np.mean([r["disc_ref_accuracy"] for r in rows])) if rows else float("nan"),
            "disc_policy_accuracy": float(np.mean([r["disc_policy_accuracy"] for r in rows])) if rows else float("nan"),
            "unseen_policy_accuracy": unseen_accuracy(rows),
            "joint_limit_violation_deg": float(max(violation.values()) if violation else 0.0)}


def package_versions() -> dict:
    import platform

    import mujoco
    import torch

    return {"torch": torch.__version__, "mujoco": mujoco.__version__, "python": platform.python_version()}


def point_targets(samples: int, points: int) -> list[int]:
    """The sample counts a suite evaluates at: ``points`` evenly spaced up to the budget."""
    return [int(round(samples * (k + 1) / points)) for k in range(points)]


def run_name(clip: str, seed: int | None) -> str:
    """A run's name: its folder under RUNS and its curve ``OUT/<name>.curve.json`` (no --seeds: the old layout)."""
    return clip if seed is None else f"{clip}-seed{seed}"


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=1_462_272, help="sample budget per clip")
    ap.add_argument("--clips", nargs="+", default=CLIPS, choices=CLIPS + DOG_CLIPS, help="humanoid clips, or the "
                    "dog's (trot pace canter spin: the converted dog3d, written to RUNS/characters/)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="clips trained at once (one core each)")
    ap.add_argument("--cores", type=int, nargs="+", help="the cores to run on (default: the first --jobs this "
                    "process may use); two suites at once take different cores")
    ap.add_argument("--threads", type=int, default=1, help="cores (and torch threads) per run, --cores split into "
                    "groups of this many; above 1 the trainer's overlap is off (the one-core runs' algorithm)")
    ap.add_argument("--seeds", type=int, nargs="+", help="train.seed of each run (runs OUT/<clip>-seed<S>; the table "
                    "adds the mean and spread over seeds at each point); default: the config's seed, in OUT/<clip>")
    ap.add_argument("--points", type=int, default=4, help="evaluations along the way (the curve)")
    ap.add_argument("--episodes", type=int, default=32, help="amprl eval episodes per evaluation [the paper's 32]")
    ap.add_argument("--eval-steps", type=int, default=600, help="evaluation episodes' time limit in control steps "
                    "[the paper's protocol: 20 s = 600]; 0: the run's own time limit")
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "suite"))
    ap.add_argument("--runs", default=str(runs_root()), help="run folders go in RUNS/<name of OUT>/ (default: "
                    "$AMPRL_RUNS or ~/.local/state/amprl/runs); OUT keeps the curves and tables")
    ap.add_argument("--config", help="a YAML file or a shipped recipe (deepmimic) every run starts from, under --set")
    ap.add_argument("--set", action="append", default=[], help="config override for every run (KEY=VALUE)")
    ap.add_argument("--report", action="store_true", help="train nothing: the table and plot of what OUT holds "
                    "(clips short of the budget are marked; a suite may be running)")
    ap.add_argument("--refresh-last", action="store_true", help="evaluate each clip's last point again with this "
                    "amprl eval (metrics added since it was evaluated) and keep the result")
    return ap


def main() -> int:
    ap = build_parser()
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    cores: queue.Queue = queue.Queue()
    allowed = sorted(os.sched_getaffinity(0))
    if a.cores and not set(a.cores) <= set(allowed):
        ap.error(f"--cores {a.cores}: this process may use only {allowed}")
    pool_cores = a.cores or allowed
    if not 1 <= a.threads <= len(pool_cores):
        ap.error(f"--threads {a.threads}: a run needs that many of the cores {pool_cores}")
    for j in range(min(a.jobs, len(pool_cores) // a.threads)):  # (more jobs than groups: they take turns)
        group = tuple(pool_cores[j * a.threads:(j + 1) * a.threads])
        cores.put(group)
    with ThreadPoolExecutor(a.jobs) as pool:
        futures = [pool.submit(suite_clip, c, s, a, cores) for s in (a.seeds or [None]) for c in a.clips]
        results = [r for r in (f.result() for f in futures) if r is not None]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout.strip()
    if not commit and (REPO / "COMMIT").exists():  # a frozen copy (git archive) of the tree runs the long suites
        commit = (REPO / "COMMIT").read_text().strip()
    doc = {"samples": a.samples, "config": a.config, "sets": a.set, "commit": commit, "command": " ".join(sys.argv),
           "versions": package_versions(), "results": results}
    if a.seeds:
        doc["over_seeds"] = over_seeds(results)
    short = any(r["trained"]["samples"] < a.samples for r in results) or len(results) < len(a.clips) * len(a.seeds or [0])
    tag = ".partial" if a.report and short else ""  # (a report on an unfinished suite never overwrites its files)
    (out / f"suite{tag}.json").write_text(json.dumps(doc, indent=1))
    v = doc["versions"]
    stamp = (f"commit `{commit}`, torch {v['torch']}, mujoco {v['mujoco']}, python {v['python']}; "
             f"`{doc['command']}`; settings {' '.join([*(['--config ' + a.config] if a.config else []), *a.set]) or '(defaults)'}\n\n")
    md = stamp + table(results) + (f"\n\nMean over seeds:\n\n{seed_table(doc['over_seeds'])}" if a.seeds else "")
    (out / f"table{tag}.md").write_text(md + "\n")
    plot(results, out / f"pose_error{tag}.png")
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
