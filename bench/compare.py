"""Two learning suites side by side, over seeds, with the difference called only where it exceeds the spread;
or several suites at one evaluation point, one row each.

    python bench/compare.py bench/results/recipe-3M-deepmimic bench/results/recipe-3M-defaults \
        [--labels recipe defaults] [--metrics pose_error_m pose_error_heading_free_m fall_rate] [--out table.md]
    python bench/compare.py --at 3000000 --clip walk FOLDER [FOLDER ...] [--labels ...]   # one row per suite,
        # and per metric the call of each row against the first

Reads only the committed curves (``<clip>-seed<S>.curve.json``): per clip, per evaluation point that every seed of
both suites has, each metric's mean ± standard deviation over seeds (divided by n, numpy's default) on each side
and the difference of the means.
The rule (the project's): a difference is **called** only when the means differ by more than the larger of the
two sides' seed ranges (max − min); otherwise it is "inside the spread". With one seed on a side its range is 0
and nothing protects the call: such a row says "1 seed" instead of calling it.
"""

from __future__ import annotations

import argparse
import json
import re
from collections import Counter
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


def cell(v: list[float], metric: str) -> str:
    """``mean ± sd (n)`` of one metric's values over seeds (falls to 2 decimals, errors to 3)."""
    d = 2 if metric == "fall_rate" else 3
    return f"{np.mean(v):.{d}f} ± {np.std(v):.{d}f} ({len(v)})"


def verdict(a: list[float], b: list[float]) -> str:
    if min(len(a), len(b)) < 2:
        return "1 seed"
    gap = abs(np.mean(a) - np.mean(b))
    spread = max(np.ptp(a), np.ptp(b))
    return f"called ({gap:.3g} > {spread:.3g})" if gap > spread else f"inside the spread ({gap:.3g} ≤ {spread:.3g})"


def compare(a: Path, b: Path, labels: tuple[str, str], metrics: list[str], clip: str | None = None) -> str:
    ca, cb = ({k: v for k, v in curves(f).items() if clip in (None, k)} for f in (a, b))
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
                lines.append(f"| {clip} | {t / 1e6:g}M | {NAMES.get(metric, metric)} | {cell(va, metric)} | "
                             f"{cell(vb, metric)} | "
                             f"{np.mean(va) - np.mean(vb):+.{d}f} | {verdict(va, vb)} |")
    return "\n".join(lines + hosts_note(ca, cb, labels))


def hosts_note(ca: dict, cb: dict, labels: tuple[str, str]) -> list[str]:
    """Where each seed's last point was trained (the ``host`` its curve records: precision and CPU), when any
    curve records it: the same seed gives another draw on another kind of machine."""
    rows, recorded = [], False
    for label, side_curves in zip(labels, (ca, cb)):
        for clip, runs in sorted(side_curves.items()):
            ran = [f"seed {s} {h.get('precision', '?')} ({h.get('cpu', '?')})" for s, c in sorted(runs.items())
                   if (h := c[-1].get("host"))]
            recorded = recorded or bool(ran)
            if not ran:
                rows.append(f"- {label}, {clip}: every seed ran before hosts were recorded")
            elif len(ran) < len(runs):
                rows.append(f"- {label}, {clip}: {', '.join(ran)}; the other seeds ran before hosts were recorded")
            else:
                rows.append(f"- {label}, {clip}: {', '.join(ran)}")
    return ["", "Where the seeds ran (precision, CPU):", *rows] if recorded else []


def summary(folders: list[Path], labels: list[str], clip: str, target: int, metrics: list[str]) -> str:
    """One row per suite at evaluation point ``target`` of ``clip``: per metric mean ± sd over its seeds, and from the
    second row on whether its difference from the first row's mean is called (the rule above) or inside the spread."""
    cols = [NAMES.get(m, m) for m in metrics]
    lines = [f"{clip} at {target / 1e6:g}M samples, mean ± sd over seeds (n); the call is against the first row", "",
             f"| suite | seeds | {' | '.join(cols)} | ran on |", "|---|---|" + "---|" * (len(cols) + 1)]
    first: dict[str, list[float]] = {}
    for i, (folder, label) in enumerate(zip(folders, labels)):
        runs = curves(folder).get(clip, {})
        seeds = [s for s, c in sorted(runs.items()) if any(p["target"] == target for p in c)]
        if not seeds:
            lines.append(f"| {label} | none at {target / 1e6:g}M |" + " |" * (len(cols) + 1))
            continue
        cells = []
        for metric in metrics:
            v = side({s: runs[s] for s in seeds}, target, metric)
            text = cell(v, metric) if v else "—"
            if i == 0:
                first[metric] = v
            elif v and first.get(metric):
                text += f"; {verdict(v, first[metric]).split(' (')[0]}"
            cells.append(text)
        lines.append(f"| {label} | {', '.join(map(str, seeds))} | {' | '.join(cells)} | {ran_on(runs, seeds, target)} |")
    return "\n".join(lines)


def ran_on(runs: dict[int, list[dict]], seeds: list[int], target: int) -> str:
    """The machines of these seeds' points at ``target`` (precision, CPU; ``host`` in the curve), counted."""
    hosts = [next(p for p in runs[s] if p["target"] == target).get("host") for s in seeds]
    kinds = Counter(f"{h.get('precision', '?')} {h.get('cpu', '?')}" if h else "not recorded" for h in hosts)
    return ", ".join(f"{k} ×{n}" for k, n in kinds.items())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", type=Path, nargs="+", help="two suites (side by side), or with --at any number")
    ap.add_argument("--at", type=int, help="one evaluation point (samples, e.g. 3000000): one row per suite")
    ap.add_argument("--clip", help="only this clip (with --at the default is walk; side by side, every shared clip)")
    ap.add_argument("--labels", nargs="+", help="one name per folder (default: the folders' names)")
    ap.add_argument("--metrics", nargs="+", default=METRICS)
    ap.add_argument("--out", type=Path, help="also write the table here")
    args = ap.parse_args()
    for f in args.folders:
        if not f.is_dir():
            raise SystemExit(f"error: {f}: not a suite folder")
    labels = args.labels or [f.name for f in args.folders]
    if len(labels) != len(args.folders):
        raise SystemExit(f"error: --labels names {len(labels)} suites, {len(args.folders)} folders given")
    if args.at is not None:
        table = summary(args.folders, labels, args.clip or "walk", args.at, args.metrics)
    elif len(args.folders) == 2:
        table = compare(*args.folders, tuple(labels), args.metrics, args.clip)
    else:
        raise SystemExit(f"error: {len(args.folders)} folders: side by side takes two; give --at for one row each")
    print(table)
    if args.out:
        args.out.write_text(table + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
