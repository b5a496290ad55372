"""Learning curves of a run from its ``metrics.jsonl``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from amprl.errors import AmprlError
from amprl.run_folder import METRICS, parse_metrics

PANELS = (("style_reward", "style reward"), ("task_reward", "task reward"), ("episode_length", "episode length (steps)"),
          ("disc_accuracy", "discriminator accuracy"), ("style_reward_std", "style reward spread over the batch"),
          ("style_reward_zero_fraction", "style reward saturated at 0 (share)"))


def read_metrics(run_dir: Path) -> list[dict]:
    path = Path(run_dir) / METRICS
    if not path.exists():
        raise AmprlError(f"{run_dir}: no {METRICS} (has it trained yet?)")
    rows, _ = parse_metrics(path)  # a last line cut short by a crash is left out
    if not rows:
        raise AmprlError(f"{path}: empty")
    for r in rows:
        r["disc_accuracy"] = 0.5 * (r.get("disc_ref_accuracy", np.nan) + r.get("disc_policy_accuracy", np.nan))
    return rows


def plot_run(run_dir: str | Path, out: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_metrics(Path(run_dir))
    x = np.array([r["samples"] for r in rows]) / 1e6
    fig, axes = plt.subplots(3, 2, figsize=(10, 9), sharex=True)
    for ax, (key, title) in zip(axes.flat, PANELS):
        y = np.array([r.get(key, np.nan) for r in rows], dtype=float)
        ax.plot(x, y, lw=0.8, alpha=0.4)
        k = max(1, len(y) // 30)
        if len(y) >= k:
            smooth = np.convolve(np.nan_to_num(y, nan=np.nanmean(y) if np.isfinite(y).any() else 0), np.ones(k) / k, mode="valid")
            ax.plot(x[k - 1:], smooth, lw=2)
        ax.set_title(title)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("samples (millions)")
    fig.suptitle(str(run_dir))
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
