"""Samples/s side by side: a baseline commit (a git worktree of it) and this tree, on the same core, in one run;
where each phase's time goes, the GFLOP/s it reaches beside the matmul peak measured here, and the whole box.

    python bench/throughput.py --baseline eff2758 [--repeats 3] [--iterations 6] [--box-samples 163840]
                               [--out bench/results/throughput]

* **per core**: ``bench/phases.py`` (default config, one torch thread) pinned to one core, baseline and this
  tree alternating ``--repeats`` times; a tree pinned to one core never overlaps (``train.overlap`` auto);
* **the roofline**: each phase's seconds per iteration, its FLOPs (counted from the network shapes: forward
  2 per multiply-add, backward 4, less the first layer's input gradient; D's gradient penalty adds its
  double backward, about 18 per multiply-add per reference sample in all — an estimate), its GFLOP/s, and
  the one-thread matmul peak of this core measured in the same run (512x1024 by 1024x512, fp32 and bf16);
  physics has no FLOPs here: its ceiling is samples per physics-second;
* **the whole box**: ``amprl train`` with the default config on every core this process may use (this tree:
  overlap on where there are 2 cores; the baseline as it was, ``train.torch_threads`` 2), samples/s from the
  metrics rows after the first iteration.

Nothing else should run meanwhile (pause learning runs with ``kill -STOP``). Writes ``OUT/result.json`` and
``OUT/table.md`` and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PHASES = ["physics", "rollout_policy", "env_other", "score", "disc_update", "ppo_batch", "ppo_update", "other"]


def worktree(ref: str, into: Path) -> Path:
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "-f", str(into), ref], check=True,
                   capture_output=True)
    return into


def commit_of(ref: str) -> str:
    return subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", ref], check=True, capture_output=True,
                          text=True).stdout.strip()


def env_for(tree: Path) -> dict:
    return {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def phases(tree: Path, core: int, iterations: int, sets: list[str]) -> dict:
    """``bench/phases.py`` of this tree, importing the amprl of ``tree``, pinned to ``core``."""
    args = [sys.executable, str(REPO / "bench" / "phases.py"), "--json", "--iterations", str(iterations),
            *[x for s in sets for x in ("--set", s)]]
    r = subprocess.run(args, env=env_for(tree), cwd=tree, capture_output=True, text=True,
                       preexec_fn=lambda: os.sched_setaffinity(0, {core}))
    if r.returncode != 0:
        raise RuntimeError(f"phases.py on {tree} failed:\n{r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def matmul_peak(core: int) -> dict:
    """One thread's GFLOP/s on a 512x1024 by 1024x512 matmul, fp32 and bf16 (best of 5 x 20)."""
    code = """
import json, time, torch
torch.set_num_threads(1)
out = {}
for name, dt in (("fp32", torch.float32), ("bf16", torch.bfloat16)):
    a, b = torch.randn(512, 1024, dtype=dt), torch.randn(1024, 512, dtype=dt)
    for _ in range(5): a @ b
    best = 1e9
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(20): a @ b
        best = min(best, (time.perf_counter() - t) / 20)
    out[name] = 2 * 512 * 1024 * 512 / best / 1e9
print(json.dumps(out))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                       preexec_fn=lambda: os.sched_setaffinity(0, {core}), env=env_for(REPO))
    return json.loads(r.stdout)


def box_rate(tree: Path, samples: int, sets: list[str]) -> dict:
    """``amprl train`` of ``tree`` with the default config on every core: samples/s after the first iteration."""
    with tempfile.TemporaryDirectory() as d:
        run = Path(d) / "run"
        args = [sys.executable, "-m", "amprl.cli.main", "train", "--out", str(run), "--max-samples", str(samples),
                *[x for s in sets for x in ("--set", s)]]
        env = {k: v for k, v in env_for(tree).items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
        r = subprocess.run(args, env=env, cwd=tree, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"amprl train on {tree} failed:\n{r.stderr[-2000:]}")
        rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x.strip()]
    first, last = rows[0], rows[-1]
    head = [line for line in r.stdout.splitlines() if line.startswith(("precision", "overlap"))]
    return {"samples_per_second": (last["samples"] - first["samples"]) / (last["wall_time"] - first["wall_time"]),
            "samples": last["samples"], "startup_lines": head, "cores": len(os.sched_getaffinity(0))}


def mlp_macs(inp: int, hidden: list[int], out: int) -> list[int]:
    dims = [inp, *hidden, out]
    return [a * b for a, b in zip(dims, dims[1:])]


def phase_flops(cfg) -> dict:
    """FLOPs per iteration of each network phase of ``cfg`` (see the module docstring)."""
    from amprl.builder import build_motion_library, model_dims

    lib = build_motion_library(cfg)
    d = model_dims(cfg, lib.character)
    pol, val = mlp_macs(d.obs_dim, cfg.ppo.hidden, d.action_dim), mlp_macs(d.obs_dim, cfg.ppo.hidden, 1)
    disc = mlp_macs(d.amp_obs_dim, cfg.amp.hidden, 1)
    n = cfg.train.steps_per_iteration * cfg.env.num_envs
    train = lambda macs: 6 * sum(macs) - 2 * macs[0]  # noqa: E731  (per sample: forward + backward)
    k = cfg.amp.batch_size * cfg.amp.updates_per_iteration
    return {"rollout_policy": 2 * sum(pol) * n, "score": 2 * sum(disc) * n, "ppo_batch": 2 * 2 * sum(val) * n,
            "ppo_update": cfg.ppo.epochs * n * (train(pol) + train(val)), "disc_update": 18 * sum(disc) * k}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default="main", help="git ref of the baseline (default: main)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=6)
    ap.add_argument("--box-samples", type=int, default=40 * 4096)
    ap.add_argument("--box-variants", action="store_true", help="also this tree on the box in fp32, and without "
                    "the overlap: what each change gives alone")
    ap.add_argument("--core", type=int, help="the core of the per-core runs (default: the last this process may use)")
    ap.add_argument("--set", action="append", default=[], help="config override for this tree's runs")
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "throughput"))
    a = ap.parse_args()
    from amprl.config import Config

    core = a.core if a.core is not None else sorted(os.sched_getaffinity(0))[-1]
    base_commit = commit_of(a.baseline)
    dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    this = commit_of("HEAD") + ("+changes" if dirty else "")
    with tempfile.TemporaryDirectory() as tmp:
        base = worktree(a.baseline, Path(tmp) / "baseline")
        try:
            runs = {"baseline": [], "this": []}
            peaks = []
            for i in range(a.repeats):
                peaks.append(matmul_peak(core))
                for name, tree, sets in (("baseline", base, []), ("this", REPO, a.set)):
                    runs[name].append(phases(tree, core, a.iterations, sets))
                    print(f"repeat {i + 1}/{a.repeats} {name}: {runs[name][-1]['samples_per_second']:.0f} samples/s "
                          f"on core {core}", flush=True)
            box = {"baseline": box_rate(base, a.box_samples, []), "this": box_rate(REPO, a.box_samples, a.set)}
            if a.box_variants:  # each of the two changes alone, on the whole box
                box["this, fp32"] = box_rate(REPO, a.box_samples, [*a.set, "train.precision=fp32"])
                box["this, no overlap"] = box_rate(REPO, a.box_samples, [*a.set, "train.overlap=false"])
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(base)], capture_output=True)
    flops = phase_flops(Config.load(overrides=a.set))
    doc = summarise(runs, peaks, box, flops, a.iterations)
    doc.update({"baseline": base_commit, "this": this, "core": core, "command": " ".join(sys.argv),
                "date": time.strftime("%Y-%m-%d %H:%M"), "torch": runs["this"][0]["torch"]})
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "result.json").write_text(json.dumps({**doc, "runs": runs}, indent=1))
    md = table(doc)
    (out / "table.md").write_text(md + "\n")
    print(md)
    return 0


def summarise(runs: dict, peaks: list[dict], box: dict, flops: dict, iterations: int) -> dict:
    med = lambda xs: statistics.median(xs)  # noqa: E731
    rate = {k: [r["samples_per_second"] for r in v] for k, v in runs.items()}
    phase = {k: {p: med([r["phase_seconds_per_iteration"].get(p, 0.0) for r in v]) for p in PHASES}
             for k, v in runs.items()}
    per_it = runs["this"][0]["samples"] / iterations
    peak = {p: med([x[p] for x in peaks]) for p in ("fp32", "bf16")}
    return {"repeats": len(rate["this"]), "per_core": {k: {"median": med(v), "min": min(v), "max": max(v)} for k, v in rate.items()},
            "per_core_ratio": med(rate["this"]) / med(rate["baseline"]), "phases": phase, "matmul_peak_gflops": peak,
            "phase_gflops": {k: {p: flops[p] / phase[k][p] / 1e9 for p in flops if phase[k][p] > 0} for k in phase},
            "physics_ceiling_samples_per_second": {k: per_it / phase[k]["physics"] for k in phase},
            "samples_per_iteration": per_it, "box": box,
            "box_ratio_to_baseline_core": box["this"]["samples_per_second"] / med(rate["baseline"]),
            "precision": runs["this"][0].get("precision")}


def table(doc: dict) -> str:
    pc, ph, g, peak = doc["per_core"], doc["phases"], doc["phase_gflops"], doc["matmul_peak_gflops"]
    lines = [f"Baseline `{doc['baseline']}` against this tree `{doc['this']}` ({doc['precision']}), core {doc['core']}, "
             f"torch {doc['torch']}, {doc['date']}; `{doc['command']}`", "",
             "| | baseline | this tree | ratio |", "|---|---|---|---|",
             f"| samples/s on one core (median, min-max of {doc['repeats']}) | "
             f"{pc['baseline']['median']:.0f} ({pc['baseline']['min']:.0f}-{pc['baseline']['max']:.0f}) | "
             f"{pc['this']['median']:.0f} ({pc['this']['min']:.0f}-{pc['this']['max']:.0f}) | "
             f"{doc['per_core_ratio']:.2f}x |",
             f"| samples/s of `amprl train` on the box ({doc['box']['this']['cores']} cores) | "
             f"{doc['box']['baseline']['samples_per_second']:.0f} | {doc['box']['this']['samples_per_second']:.0f} | "
             f"{doc['box']['this']['samples_per_second'] / doc['box']['baseline']['samples_per_second']:.2f}x "
             f"({doc['box_ratio_to_baseline_core']:.2f}x the baseline's one core) |",
             *[f"| samples/s of `amprl train` on the box, {k} | | {v['samples_per_second']:.0f} | "
               f"{v['samples_per_second'] / doc['box']['baseline']['samples_per_second']:.2f}x |"
               for k, v in doc["box"].items() if k.startswith("this, ")], "",
             f"Roofline, one core (matmul peak here: {peak['fp32']:.0f} GFLOP/s fp32, {peak['bf16']:.0f} bf16):", "",
             "| phase | baseline s/iteration | this tree s/iteration | this tree's share | GFLOP/s baseline → this | "
             "of the peak (fp32 → bf16) |", "|---|---|---|---|---|---|"]
    total = sum(ph["this"].values())
    for p in PHASES:
        gf = (f"{g['baseline'][p]:.0f} → {g['this'][p]:.0f}" if p in g["this"] else "—")
        of = (f"{g['baseline'][p] / peak['fp32']:.2f} → {g['this'][p] / peak[doc['precision'] or 'fp32']:.2f}"
              if p in g["this"] else "—")
        lines.append(f"| {p} | {ph['baseline'][p]:.3f} | {ph['this'][p]:.3f} | {100 * ph['this'][p] / total:.0f} % | "
                     f"{gf} | {of} |")
    ceil = doc["physics_ceiling_samples_per_second"]
    lines.append(f"\nPhysics alone would allow {ceil['this']:.0f} samples/s on one core "
                 f"({ceil['this'] / pc['this']['median']:.2f}x this tree's rate).")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
