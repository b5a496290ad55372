"""Discriminator health: the two ways D stops shaping the policy, seen and warned about.

:class:`StrengthMonitor` watches D on the batch it scores (the newest, which it has not trained on):

* **too strong** (+1): its accuracy there is above ``amp.unseen_accuracy_band`` *and* the style reward is 0 on
  more than half of the batch (:data:`SATURATED_SHARE`; LSGAN's clip, D ≤ −1): those transitions give the policy
  no style gradient;
* **too weak** (−1): its accuracy is below the band: D calls the current policy "reference"; its negatives are
  stale, it grades an old policy (walk from 2M samples with the earlier defaults' replay).

Accuracy alone does not make D too strong. Under the defaults (the authors' D balance) its unseen accuracy is
0.91–1.00 from 1M samples on walk, spinkick and the dog's trot and pace, in the runs that imitate best here
(docs/results.md), while the style reward stays unclipped (on the dog's pace at 1.5M, a share of 0.000–0.001 of
each batch at 0; 2026-12-24). A warning on accuracy alone fired in every such run: it went, with the one on D's
accuracy over its own training batches (``amp.overpower_accuracy``, docs/changelog.md). (Steering D's step size
towards a target accuracy was measured and retired too.)
"""

from __future__ import annotations

import logging

log = logging.getLogger("amprl")

SATURATED_SHARE = 0.5  # "most of the batch": the share of a scored batch at r_S = 0 that makes D too strong


class StrengthMonitor:
    """Watches D on the batch it scores (unseen by it). :meth:`update` returns the state: +1 too strong (above the
    band and clipped on most of the batch for ``patience`` batches), −1 too weak (below the band), 0 neither."""

    HINTS = {  # docs/experiments/fresh-negatives.md (walk, under the defaults of the time)
        +1: "Those transitions give the policy no style gradient. What shrinks D's margins: a larger "
            "amp.grad_penalty or a smaller amp.learning_rate (the defaults are the authors' balance, docs/recipes.md; "
            "neither change is measured against this state here)",
        -1: "D calls the current policy's transitions 'reference': it is grading an older policy, whose samples "
            "fill its replay. Give it fresher negatives: amp.current_batch_fraction=0.5 (walk: accuracy 0.01-0.22 "
            "→ 0.86-0.89) or a smaller amp.replay_iterations",
    }

    def __init__(self, band: tuple[float, float] = (0.3, 0.95), patience: int = 20):
        self.low, self.high = band
        self.patience = patience
        self.streak = 0  # > 0: batches in a row too strong; < 0: below the band
        self.state = 0

    def side(self, unseen_accuracy: float, zero_share: float) -> int:
        if unseen_accuracy > self.high and zero_share > SATURATED_SHARE:
            return 1
        return -1 if unseen_accuracy < self.low else 0

    def update(self, unseen_accuracy: float, zero_share: float) -> int:
        """One scored batch: D's accuracy on it and the share of it whose style reward is 0."""
        side = self.side(unseen_accuracy, zero_share)
        if side == 0 or (self.streak and (self.streak > 0) != (side > 0)):
            self.streak = side
        else:
            self.streak += side
        if side == 0:
            self.state = 0
        elif abs(self.streak) >= self.patience:
            if self.state != side:
                self._warn(side, unseen_accuracy, zero_share)
            self.state = side
        return self.state

    def _warn(self, side: int, unseen_accuracy: float, zero_share: float) -> None:
        if side > 0:
            log.warning("discriminator too strong: for %d batches its accuracy on the batch it scores (unseen by it) "
                        "has been above %.2f and the style reward 0 on more than %.0f%% of the batch (now %.2f and "
                        "%.0f%%). %s.", self.patience, self.high, 100 * SATURATED_SHARE, unseen_accuracy,
                        100 * zero_share, self.HINTS[1])
        else:
            log.warning("discriminator accuracy on the batch it scores (unseen by it) has been below %.2f for %d "
                        "batches (now %.2f). %s.", self.low, self.patience, unseen_accuracy, self.HINTS[-1])
