"""Policy lag: its one definition, and the budget that keeps an actor's data within it.

``policy_lag`` is what the replay drops by, what the learner reports, and what the actor budgets for.
:class:`LagBudget` is the actor's side, pure (time is passed in), so it is unit-tested on its own:
a new rollout starts only when the lag it will have when the learner takes it — this actor's rollouts
still queued in the replay, plus one while the learner is mid-update — is at most ``max_lag``, and at
most ``max_lag + 1`` rollouts use one policy version. Two exceptions keep a run from stalling:

* **starving**: the learner is idle at this actor's version two rollout-times after its last send (the
  actor meant to fill the batch died or is slow): another rollout with this version is collected; it is
  consumed with that batch, at the same lag;
* **given up**: a rollout not taken for ``give_up_seconds`` (lost with a replay that restarted) is no
  longer waited for.
"""

from __future__ import annotations

import collections
from enum import Enum

Version = tuple[int, int]


def policy_lag(seg: Version, learner: Version) -> int | None:
    """Updates between a segment's behaviour policy and the learner's; None if the policy was lost
    (a newer-than-learner version from an older incarnation, or a future incarnation)."""
    if seg[0] > learner[0] or seg[1] > learner[1]:
        return None
    return learner[1] - seg[1]


class Decision(Enum):
    COLLECT = "collect"
    WAIT_VERSION = "wait for a new policy version"
    WAIT_CONSUMED = "wait for the learner to take a queued rollout"


class LagBudget:
    def __init__(self, max_lag: int, give_up_seconds: float):
        self.max_lag, self.give_up_seconds = max_lag, give_up_seconds
        self.version: Version | None = None
        self.used = 0  # rollouts collected with ``version``
        self.queued: collections.deque[int] = collections.deque()  # last seq_no of each rollout not yet taken
        self.progress = self.last_sent = 0.0
        self.rollout_seconds = 0.0

    def start(self, now: float) -> None:
        self.progress = self.last_sent = now

    def on_version(self, version: Version) -> bool:
        """The newest policy version; True when it is new to this actor (its rollout count restarts)."""
        if version == self.version:
            return False
        self.version, self.used = version, 0
        return True

    def on_taken(self, through_seq: int, now: float) -> int | None:
        """The learner has taken this actor's messages up to ``through_seq``. Returns the seq_no of a
        rollout given up on (waited for longer than ``give_up_seconds``), else None."""
        while self.queued and self.queued[0] <= through_seq:
            self.queued.popleft()
            self.progress = now
        if self.queued and now - self.progress > self.give_up_seconds:
            self.progress = now
            return self.queued.popleft()
        return None

    def decide(self, busy: bool, head: Version | None, now: float) -> Decision:
        """``busy``: the learner (of the newest incarnation) is mid-update; ``head``: the newest published
        version (None when Redis lost the pointer)."""
        if self.version is None:
            return Decision.WAIT_VERSION
        over_budget = self.used > self.max_lag or len(self.queued) + busy > self.max_lag
        if not over_budget:
            return Decision.COLLECT
        starving = (not busy and (head is None or head == self.version)
                    and now - self.last_sent > max(2.0 * self.rollout_seconds, 0.5))
        if starving:
            return Decision.COLLECT
        return Decision.WAIT_VERSION if self.used > self.max_lag else Decision.WAIT_CONSUMED

    def on_collected(self, last_seq: int, now: float, rollout_seconds: float) -> None:
        self.used += 1
        self.queued.append(last_seq)
        self.rollout_seconds = rollout_seconds
        self.progress = self.last_sent = now
