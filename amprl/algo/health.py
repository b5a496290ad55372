"""Discriminator health: the two ways D stops shaping the policy, seen and warned about.

* **Overpowering** (:class:`OverpowerMonitor`): D separates reference and policy samples of its own
  training batches completely; the style reward is shaped by its margin alone.
* **Strength on the unseen batch** (:class:`StrengthMonitor`): D's accuracy on the newest batch, which
  it has not trained on, leaves ``amp.unseen_accuracy_band``. Above it, D calls nearly every transition
  of the current policy "policy" and the style reward is near 0 on most of the batch (spinkick from 5M
  samples; fresh negatives on walk); below it, D calls the current policy "reference": its negatives
  are stale, it grades an old policy (walk from 2M samples with the default replay).

Both warn once per streak with what our measurements say helps, and report a flag in the metrics row. (Steering
D's step size towards a target accuracy instead was measured and retired: docs/changelog.md.)
"""

from __future__ import annotations

import logging

log = logging.getLogger("amprl")


class OverpowerMonitor:
    """Warns when the discriminator's accuracy stays above ``threshold`` (style reward collapsing),
    with what helped in our measurements."""

    # docs/experiments/discriminator-health.md and discriminator-defaults.md (walk, under earlier defaults)
    HINT = ("raise amp.grad_penalty (50 helped with the retired Adam D) or lower amp.learning_rate (with the SGD D, "
            "1e-5 separated the policy completely where 2.5e-6 kept D's unseen accuracy at 0.6-0.9); fewer "
            "amp.updates_per_iteration did not help with the Adam D")

    def __init__(self, threshold: float = 0.99, patience: int = 10):
        self.threshold, self.patience, self.streak = threshold, patience, 0
        self.hint = self.HINT

    def update(self, ref_acc: float, pol_acc: float) -> bool:
        acc = 0.5 * (ref_acc + pol_acc)
        self.streak = self.streak + 1 if acc > self.threshold else 0
        if self.streak == self.patience:
            log.warning("discriminator accuracy has been above %.2f for %d updates: it separates the policy from "
                        "the reference completely, so the style reward is shaped by its margin alone. What helped "
                        "in our benchmarks (docs/experiments/discriminator-health.md): %s.",
                        self.threshold, self.patience, self.hint)
            return True
        return False



class StrengthMonitor:
    """Watches D's accuracy on the batch it scores (unseen by it). :meth:`update` returns the state:
    +1 D too strong (above the band for ``patience`` batches), −1 too weak (below it), 0 inside."""

    HINTS = {  # docs/experiments/fresh-negatives.md and longer-horizon.md (walk, spinkick)
        +1: "D separates the current policy from the clips on almost every transition it has not trained on, so "
            "the style reward is near 0 on most of the batch and carries little gradient. Weaken it: lower "
            "amp.learning_rate (with fresh negatives, 2.5e-6 instead of 1e-5 kept walk and spinkick at 0.6-0.9; "
            "w_gp 50 kept walk at 0.97-0.99)",
        -1: "D calls the current policy's transitions 'reference': it is grading an older policy, whose samples "
            "fill its replay. Give it fresher negatives: amp.current_batch_fraction=0.5 (walk: accuracy 0.01-0.22 "
            "→ 0.86-0.89) or a smaller amp.replay_iterations",
    }

    def __init__(self, band: tuple[float, float] = (0.3, 0.95), patience: int = 20):
        self.low, self.high = band
        self.patience = patience
        self.streak = 0  # > 0: batches in a row above the band; < 0: below it
        self.state = 0

    def update(self, unseen_accuracy: float) -> int:
        side = 1 if unseen_accuracy > self.high else -1 if unseen_accuracy < self.low else 0
        if side == 0 or (self.streak and (self.streak > 0) != (side > 0)):
            self.streak = side
        else:
            self.streak += side
        if side == 0:
            self.state = 0
        elif abs(self.streak) >= self.patience:
            if self.state != side:
                log.warning("discriminator accuracy on the batch it scores (unseen by it) has been %s %.2f for %d "
                            "batches (now %.2f). %s.", "above" if side > 0 else "below",
                            self.high if side > 0 else self.low, self.patience, unseen_accuracy, self.HINTS[side])
            self.state = side
        return self.state
