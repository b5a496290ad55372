"""The learning suite's report: the per-run table, the mean ± spread over seeds at each point every seed reached,
and the pose-error plot (bench/learning_suite.py writes them to ``OUT/table.md``, ``OUT/suite.json`` and
``OUT/pose_error.png``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

# AMP's pose error on these clips [paper, Table 3: 3 seeds x 32 episodes, 100-300M samples each]
PAPER_POSE_ERROR_M = {"walk": 0.030, "jog": 0.056, "run": 0.075, "spinkick": 0.058, "backflip": 0.150, "roll": 0.088,
                      "canter": 0.034, "pace": 0.024, "spin": 0.086, "trot": 0.026}
SEED_KEYS = ("pose_error_m", "pose_error_horizon_m", "pose_error_heading_free_m", "fall_rate", "episode_length",
             "unseen_policy_accuracy")


def over_seeds(results: list[dict]) -> list[dict]:
    """Per clip and eval point reached by every seed of it: mean and spread (std) of :data:`SEED_KEYS`."""
    out = []
    for clip in dict.fromkeys(r["clip"] for r in results):
        runs = [r for r in results if r["clip"] == clip]
        targets = set.intersection(*({p["target"] for p in r["curve"]} for r in runs))
        points = []
        for t in sorted(targets):
            ps = [next(p for p in r["curve"] if p["target"] == t) for r in runs]
            stats = {}
            for k in SEED_KEYS:
                v = [p[k] for p in ps if p.get(k) is not None]
                if v:
                    stats[k] = {"mean": float(np.mean(v)), "std": float(np.std(v)), "n": len(v)}
            points.append({"target": t, **stats})
        untrained = {k: float(np.mean([r["untrained"][k] for r in runs if k in r["untrained"]]))
                     for k in ("pose_error_m", "fall_rate", "episode_length")}
        out.append({"clip": clip, "seeds": [r["seed"] for r in runs], "untrained": untrained, "points": points})
    return out


def seed_table(summary: list[dict]) -> str:
    lines = ["| clip | seeds | samples | pose error (m), mean ± std | heading-free (m) | untrained | falls | episode length "
             "| D unseen-batch acc. |", "|---|---|---|---|---|---|---|---|---|"]
    for c in summary:
        for p in c["points"]:
            f = lambda k, d=3: (f"{p[k]['mean']:.{d}f} ± {p[k]['std']:.{d}f}" if k in p else "—")  # noqa: E731
            lines.append(f"| {c['clip']} | {len(c['seeds'])} | {p['target'] / 1e6:g}M | {f('pose_error_m')} | "
                         f"{f('pose_error_heading_free_m')} | {c['untrained']['pose_error_m']:.3f} | {f('fall_rate', 2)} | {f('episode_length', 0)} | "
                         f"{f('unseen_policy_accuracy', 2)} |")
    return "\n".join(lines)


def table(results: list[dict]) -> str:
    lines = ["| clip | limit violation (°) | episode length untrained → trained | fall rate | pose error (m) untrained → trained | change | pose error over 2 s (m) | eval style reward | D acc. ref / policy / unseen policy | goal met |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        u, t = r["untrained"], r["trained"]
        clip = r["clip"] if r.get("seed") is None else f"{r['clip']} (seed {r['seed']})"
        clip = clip if t["samples"] >= r.get("budget", 0) else f"{clip} (at {t['samples']:,} samples)"
        change = (t["pose_error_m"] - u["pose_error_m"]) / u["pose_error_m"]
        fixed = (f"{u['pose_error_horizon_m']:.3f} → {t['pose_error_horizon_m']:.3f}"  # evals from before it existed lack it
                 if "pose_error_horizon_m" in u and "pose_error_horizon_m" in t else "—")
        unseen = "—" if r.get("unseen_policy_accuracy") is None else f"{r['unseen_policy_accuracy']:.2f}"
        goal = change <= -0.25 and t["episode_length"] >= 3 * u["episode_length"] and (
            r["clip"] != "walk" or t["pose_error_m"] <= 0.10)
        lines.append(f"| {clip} | {r['joint_limit_violation_deg']:.1f} | {u['episode_length']:.0f} → {t['episode_length']:.0f} | "
                     f"{u['fall_rate']:.2f} → {t['fall_rate']:.2f} | {u['pose_error_m']:.3f} → {t['pose_error_m']:.3f} | "
                     f"{100 * change:+.0f} % | {fixed} | {t['style_reward']:.3f} | {r['disc_ref_accuracy']:.2f} / "
                     f"{r['disc_policy_accuracy']:.2f} / {unseen} | {'yes' if goal else 'no'} |")
    return "\n".join(lines)


def plot(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    key = "pose_error_horizon_m"  # the fixed-window error, where every evaluation of the suite has it
    horizon = all(key in p for r in results for p in [r["untrained"], *r["curve"]])
    fig, ax = plt.subplots(1, 3 if horizon else 2, figsize=(16 if horizon else 11, 4))
    for r in results:
        xs = [0] + [p["samples"] / 1e6 for p in r["curve"]]
        points = [r["untrained"], *r["curve"]]
        label = r["clip"] if r.get("seed") is None else f"{r['clip']} s{r['seed']}"
        line, = ax[0].plot(xs, [p["pose_error_m"] for p in points], "o-", label=label)
        ax[0].axhline(PAPER_POSE_ERROR_M[r["clip"]], color=line.get_color(), ls="--", lw=1)
        ax[1].plot(xs, [p["episode_length"] for p in points], "o-", label=label)
        if horizon:
            ax[2].plot(xs, [p[key] for p in points], "o-", label=label)
    ax[0].set_ylabel("DTW pose error (m); dashed: the paper's (Table 3)")
    ax[1].set_ylabel("episode length (steps)")
    if horizon:
        ax[2].set_ylabel("pose error over the first 2 s, falls included (m)")
    for x in ax:
        x.set_xlabel("samples (M)")
        x.grid(alpha=0.3)
    ax[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
