"""Training progress: a rich progress bar on a terminal, a line per few iterations otherwise."""

from __future__ import annotations

import sys
import time

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn


class TrainProgress:
    def __init__(self, start_samples: int, every: int = 5):
        self.tty = sys.stderr.isatty()
        self.console = Console(stderr=True)
        self.every = every
        self.start = start_samples
        self.t0 = time.perf_counter()
        self.progress = None
        if self.tty:
            self.progress = Progress(
                TextColumn("[bold]it {task.fields[it]}"), BarColumn(), TextColumn("{task.completed:,.0f}/{task.total:,.0f}"),
                TextColumn("{task.fields[rate]:,.0f} samples/s"), TextColumn("style {task.fields[style]:.3f}"),
                TextColumn("task {task.fields[taskr]:.3f}"), TextColumn("ep.len {task.fields[eplen]:.0f}"),
                TextColumn("D acc {task.fields[dacc]:.2f}"), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                console=self.console, transient=False)
            self.progress.start()
            self.task = self.progress.add_task("train", total=1, completed=start_samples, it=0, rate=0.0, style=0.0,
                                               taskr=0.0, eplen=0.0, dacc=0.0)

    def update(self, m: dict, total: int) -> None:
        dacc = 0.5 * (m.get("disc_ref_accuracy", 0.0) + m.get("disc_policy_accuracy", 0.0))
        rate = (m["samples"] - self.start) / max(time.perf_counter() - self.t0, 1e-9)
        if self.progress is not None:
            self.progress.update(self.task, total=total, completed=m["samples"], it=m["iteration"], rate=rate,
                                 style=m["style_reward"], taskr=m["task_reward"], eplen=m["episode_length"], dacc=dacc)
        elif m["iteration"] % self.every == 0 or m["samples"] >= total:
            left = (total - m["samples"]) / max(rate, 1e-9)
            print(f"it {m['iteration']:5d}  samples {m['samples']:>10,}/{total:,}  {rate:7.0f}/s  "
                  f"style {m['style_reward']:.3f}  task {m['task_reward']:.3f}  ep.len {m['episode_length']:6.1f}  "
                  f"D acc {dacc:.2f}  ETA {left / 60:6.1f} min", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
