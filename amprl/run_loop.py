"""The embedded trainer's loop: iterate to the budget, log, export metrics, checkpoint, stop cleanly on a signal."""

from __future__ import annotations

import logging
import signal
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from amprl.train import Trainer

log = logging.getLogger("amprl")


class StopFlag:
    """First Ctrl-C or SIGTERM (``kill``, ``docker stop``, a Kubernetes pod's end): finish the current
    iteration, checkpoint, stop; ``how`` names the signal. A second one: stop at once."""

    SIGNALS = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}

    def __init__(self):
        self.stop = False
        self.how: str | None = None
        self._old: dict = {}

    def __enter__(self):
        def handler(signum, frame):
            if self.stop:
                raise KeyboardInterrupt
            self.stop, self.how = True, self.SIGNALS[signum]
            log.warning("%s: finishing this iteration, then saving a checkpoint (Ctrl-C again to abort)", self.how)

        self._old = {s: signal.signal(s, handler) for s in self.SIGNALS}
        return self

    def __exit__(self, *exc):
        for s, old in self._old.items():
            signal.signal(s, old)
        return False


def export_iteration(telemetry, trainer: Trainer, row: dict) -> None:
    """The embedded trainer's Prometheus metrics after an iteration (``amprl train --metrics-port``)."""
    telemetry.observe_row(row)
    telemetry.inc("amprl_iterations_total")
    n = trainer.cfg.train.steps_per_iteration * trainer.cfg.env.num_envs
    telemetry.inc("amprl_trained_samples_total", n)
    telemetry.inc("amprl_env_steps_total", n)
    telemetry.inc("amprl_style_terminations_total", row.get("style_terminations", 0))
    telemetry.observe("amprl_policy_lag_updates", row["policy_lag"])  # (1 per overlapped iteration, else 0)
    telemetry.set("amprl_policy_version_updates", trainer.policy_version[1])
    telemetry.set("amprl_policy_version_incarnation", trainer.policy_version[0])
    if trainer.cfg.amp.updates_per_iteration > 0:
        telemetry.inc("amprl_disc_rounds_total")
        telemetry.set("amprl_disc_version_rounds", trainer.iteration)


def run_training(trainer: Trainer, max_samples: int, logger, progress, telemetry=None) -> str:
    """Iterate until ``max_samples``; checkpoint every ``checkpoint_every`` iterations and at the end.
    Returns ``"max_samples"``, or the signal that stopped it (``"Ctrl-C"``, ``"SIGTERM"``)."""
    cfg = trainer.cfg.train
    reason = "max_samples"
    with StopFlag() as flag:
        while trainer.samples < max_samples:
            m = trainer.train_iteration()
            logger.log(m)
            if telemetry is not None:
                export_iteration(telemetry, trainer, m)
            progress.update(m, max_samples)
            if trainer.iteration % cfg.checkpoint_every == 0:
                trainer.save()
            if flag.stop:
                reason = flag.how
                break
    trainer.save()
    return reason
