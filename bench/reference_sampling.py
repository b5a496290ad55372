"""The discriminator's reference batch, timed side by side: a baseline commit (a git worktree of it) and this tree,
on the same core, alternating, in one run; and whether the two trees draw the same numbers.

    python bench/reference_sampling.py --baseline 935a079 [--repeats 3] [--calls 5] [--core 1]
                                       [--out bench/results/reference-sampling]

Each D round draws ``amp.updates_per_iteration × amp.batch_size`` reference transitions (8,192 under the defaults:
16,384 poses through forward kinematics and Φ), ``MotionLibrary.sample_amp_obs``. Timed for the humanoid's walk
and the converted dog's trot (written once by this tree's converter, read by both trees), best of ``--calls``
calls per repeat. Both trees draw from the same seed; the largest difference between their batches is reported.
Nothing else should run on the core meanwhile (pause learning runs with ``kill -STOP``). Writes
``OUT/result.json`` and ``OUT/table.md`` and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))
from learning_suite import fixture, fixtures_root  # noqa: E402
from throughput import commit_of, env_for, worktree  # noqa: E402

PROBE = """
import json, sys, time
import numpy as np
from amprl.character import load_character
from amprl.motion.library import MotionLibrary
character, clip, n, calls, dump = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
lib = MotionLibrary.from_paths([clip], character=load_character(character), world_root=True)
np.save(dump, lib.sample_amp_obs(n, 2, 1 / 30, np.random.default_rng(0)))
rng, best = np.random.default_rng(1), 1e9
for _ in range(calls):
    t = time.perf_counter()
    lib.sample_amp_obs(n, 2, 1 / 30, rng)
    best = min(best, time.perf_counter() - t)
print(json.dumps({"ms": best * 1e3}))
"""


def probe(tree: Path, core: int, character: str, clip: Path, n: int, calls: int, dump: Path) -> float:
    r = subprocess.run([sys.executable, "-c", PROBE, character, str(clip), str(n), str(calls), str(dump)],
                       env=env_for(tree), cwd=tree, capture_output=True, text=True,
                       preexec_fn=lambda: os.sched_setaffinity(0, {core}))
    if r.returncode != 0:
        raise RuntimeError(f"the probe on {tree} failed:\n{r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])["ms"]


def dog_character(into: Path) -> str:
    from amprl.character.deepmimic_file import load_character_file
    from amprl.character.deepmimic_mjcf import write_character

    src = fixtures_root() / "deepmimic_dog3d"
    out = into / "dog3d.xml"
    write_character(load_character_file(src / "characters" / "dog3d.txt", src / "controllers" / "dog3d_rot_ctrl.txt"),
                    out)
    return str(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", required=True, help="git ref of the baseline")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--calls", type=int, default=5)
    ap.add_argument("--core", type=int, help="default: the last core this process may use")
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "reference-sampling"))
    a = ap.parse_args()
    if a.repeats < 1 or a.calls < 1:
        ap.error("--repeats and --calls must be at least 1")
    from amprl.algo.amp import disc_samples_per_round
    from amprl.config import Config

    core = a.core if a.core is not None else sorted(os.sched_getaffinity(0))[-1]
    n = disc_samples_per_round(Config())
    rows = []
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        trees = {"baseline": worktree(a.baseline, d / "baseline"), "this tree": REPO}
        cases = {"humanoid walk": ("humanoid", fixture("walk")), "dog trot": (dog_character(d), fixture("trot"))}
        for case, (character, clip) in cases.items():
            ms = {k: [] for k in trees}
            for _ in range(a.repeats):
                for k, tree in trees.items():
                    ms[k].append(probe(tree, core, character, clip, n, a.calls, d / f"{k}.npy"))
            diff = float(np.abs(np.load(d / "baseline.npy") - np.load(d / "this tree.npy")).max())
            base, this = min(ms["baseline"]), min(ms["this tree"])
            rows.append({"case": case, "transitions": n, "baseline_ms": ms["baseline"], "this_ms": ms["this tree"],
                         "speedup": base / this, "max_abs_difference": diff})
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(trees["baseline"])], check=False)
    dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    head = commit_of("HEAD") + ("+changes" if dirty else "")
    lines = [f"Reference batch of one D round ({n} transitions), core {core}: baseline {commit_of(a.baseline)} against "
             f"{head}, best of {a.calls} calls, {a.repeats} repeats alternating", "",
             "| case | baseline (ms) | this tree (ms) | speed-up | largest difference |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {min(r['baseline_ms']):.1f} | {min(r['this_ms']):.1f} | {r['speedup']:.2f}× | "
                     f"{r['max_abs_difference']:.1e} |")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "result.json").write_text(json.dumps({"baseline": commit_of(a.baseline), "this": head, "core": core,
                                                 "rows": rows}, indent=1) + "\n")
    (out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
