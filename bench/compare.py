"""Two learning suites side by side, over seeds, with the difference called only where it exceeds the spread.

    python bench/compare.py bench/results/recipe-3M-deepmimic bench/results/recipe-3M-defaults \
        [--labels recipe defaults] [--metrics pose_error_m pose_error_heading_free_m fall_rate] [--out table.md]

Reads only the committed curves (``<clip>-seed<S>.curve.json``): per clip, per evaluation point that every seed of
both suites has, each metric's mean ± standard deviation over seeds on each side and the difference of the means.
The rule (the project's): a difference is **called** only when the means differ by more than the larger of the
two sides' seed ranges (max − min); otherwise it is "inside the spread". With one seed on a side its range is 0
and nothing protects the call: such a row says "1 seed" instead of calling it.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np

METRICS = ["pose_error_m", "pose_error_heading_free_m", "pose_error_horizon_m", "fall_rate"]
NAMES = {"pose_error_m": "pose error (m)", "pose_error_heading_free_m": "heading-free (m)",
         "pose_error_horizon_m": "first 2 s (m)", "fall_rate": "falls"}


def curves(folder: Path) -> dict[str, dict[int, list[dict]]]:
    """``{clip: {seed: curve}}`` of the seeded curves in a suite's folder."""
    out: dict[str, dict[int, list[dict]]] = {}
    for f in sorted(folder.glob("*-seed*.curve.json")):
        m = re.fullmatch(r"(.+)-seed(\d+)\.curve\.json", f.name)
        if m:
            out.setdefault(m.group(1), {})[int(m.group(2))] = json.loads(f.read_text())
    return out


def side(runs: dict[int, list[dict]], target: int, metric: str) -> list[float]:
    vals = []
    for curve in runs.values():
        p = next((p for p in curve if p["target"] == target), None)
        if p is None or metric not in p:
            return []
        vals.append(float(p[metric]))
    return vals


def verdict(a: list[float], b: list[float]) -> str:
    if min(len(a), len(b)) < 2:
        return "1 seed"
    gap = abs(np.mean(a) - np.mean(b))
    spread = max(np.ptp(a), np.ptp(b))
    return f"called ({gap:.3g} > {spread:.3g})" if gap > spread else f"inside the spread ({gap:.3g} ≤ {spread:.3g})"


def compare(a: Path, b: Path, labels: tuple[str, str], metrics: list[str]) -> str:
    ca, cb = curves(a), curves(b)
    lines = [f"| clip | samples | metric | {labels[0]} (seeds) | {labels[1]} (seeds) | difference | call |",
             "|---|---|---|---|---|---|---|"]
    for clip in sorted(set(ca) & set(cb)):
        targets = sorted(set.intersection(*({p["target"] for p in c} for c in [*ca[clip].values(), *cb[clip].values()])))
        for t in targets:
            for metric in metrics:
                va, vb = side(ca[clip], t, metric), side(cb[clip], t, metric)
                if not va or not vb:
                    continue
                d = 3 if metric != "fall_rate" else 2
                cell = lambda v: f"{np.mean(v):.{d}f} ± {np.std(v):.{d}f} ({len(v)})"  # noqa: E731
                lines.append(f"| {clip} | {t / 1e6:g}M | {NAMES.get(metric, metric)} | {cell(va)} | {cell(vb)} | "
                             f"{np.mean(va) - np.mean(vb):+.{d}f} | {verdict(va, vb)} |")
    return "\n".join(lines + hosts_note(ca, cb, labels))


def hosts_note(ca: dict, cb: dict, labels: tuple[str, str]) -> list[str]:
    """Where each seed's last point was trained (the ``host`` its curve records: precision and CPU), when any
    curve records it: the same seed gives another draw on another kind of machine."""
    rows = []
    for label, side_curves in zip(labels, (ca, cb)):
        for clip, runs in sorted(side_curves.items()):
            ran = [f"seed {s} {h.get('precision', '?')} ({h.get('cpu', '?')})" for s, c in sorted(runs.items())
                   if (h := c[-1].get("host"))]
            if ran:
                rows.append(f"- {label}, {clip}: {', '.join(ran)}; the other seeds ran before hosts were recorded"
                            if len(ran) < len(runs) else f"- {label}, {clip}: {', '.join(ran)}")
    return ["", "Where the seeds ran (precision, CPU):", *rows] if rows else []


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--labels", nargs=2, help="column names (default: the folders' names)")
    ap.add_argument("--metrics", nargs="+", default=METRICS)
    ap.add_argument("--out", type=Path, help="also write the table here")
    args = ap.parse_args()
    for f in (args.a, args.b):
        if not f.is_dir():
            raise SystemExit(f"{f}: not a suite folder")
    table = compare(args.a, args.b, tuple(args.labels or (args.a.name, args.b.name)), args.metrics)
    print(table)
    if args.out:
        args.out.write_text(table + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
