"""The replay's two tables and what they guarantee.

**PPO queue** (FIFO): every segment inserted is handed out at most once, in insertion order.
Inserts block while the queue holds ``capacity`` transitions (back-pressure reaches the actors).
At sample time, segments whose behaviour policy is more than ``max_policy_lag`` learner updates
behind the learner's version (or from a policy a restarted learner lost) are dropped and counted.

**AMP table**: the policy AMP features of every inserted segment, kept with
:class:`amprl.algo.amp.PolicyFeatureReplay`'s semantics (all kept until full, then each new one
replaces a random old one with ``keep_prob``; the newest batch's worth kept in order, from which
``amp.current_batch_fraction`` of each D sample is drawn), sampled uniformly with replacement by the
discriminator. A **rate limiter** holds D to the embedded trainer's ratio of D samples to inserted
transitions: a sample waits while it would put D ahead of that ratio, and inserts wait while D is
more than ``rounds_behind`` rounds behind it. A D round that samples while the table holds more than
that round's share of inserts (a D behind, or actors ahead) is counted (``amp_rounds_ahead_total``,
``amp_ahead_transitions_total``): it may train on the batch its weights will score.
"""

from __future__ import annotations

import collections
import threading
import time
from dataclasses import dataclass

import numpy as np
import torch

from amprl.algo.amp import PolicyFeatureReplay
from amprl.algo.lag import policy_lag  # noqa: F401  (the one definition; re-exported for the tests)


@dataclass
class QueuedSegment:
    """What the PPO queue holds per segment: its wire encoding as received and validated (handed out
    as it is, never decoded or re-encoded here) and what the queue orders, bounds and counts it by."""

    data: bytes
    steps: int
    policy_version: tuple[int, int]
    actor_id: str
    env_index: int
    seq_no: int = 0


class ReplayTables:
    def __init__(self, capacity_transitions: int, amp: PolicyFeatureReplay, samples_per_insert: float, round_size: int,
                 rounds_behind: int, seed: int = 0, amp_recent_fraction: float = 0.0):
        self.capacity = capacity_transitions
        self.queue: collections.deque[QueuedSegment] = collections.deque()
        self.queue_transitions = 0
        # amp: the D's policy-feature table, built as the embedded trainer builds its own (amprl.algo.amp.feature_replay);
        # amp_recent_fraction: the share of each D sample drawn from its newest batch
        self.amp = amp
        self.amp_recent_fraction = amp_recent_fraction
        self.rng = np.random.default_rng(seed)
        self.spi, self.round_size, self.rounds_behind = samples_per_insert, round_size, rounds_behind
        self.cond = threading.Condition()
        self.closed = False
        self.learner_version = (0, 0)
        self.last_consumed: dict[str, tuple[int, int]] = {}  # actor → (seq_no, env_index) last handed out
        self.taken_seq: dict[str, int] = {}  # actor → highest seq_no taken out of the queue (consumed or stale)
        self.c = collections.Counter()  # counters (names as in InfoResponse)
        self.blocked = {"insert": 0.0, "sample": 0.0}
        self.lag_sum = 0.0
        self.lag_n = 0
        self._rates = collections.deque(maxlen=64)  # (time, inserted_transitions, consumed_transitions)

    # ------------------------------------------------------------------------------ limiter
    def _amp_allowance(self) -> float:
        return self.spi * self.c["amp_inserted_transitions"]

    def _insert_allowed(self, n: int) -> bool:
        room = self.queue_transitions + n <= self.capacity or not self.queue
        behind = self._amp_allowance() - self.c["amp_samples_total"] <= self.rounds_behind * self.round_size
        return room and (behind or self.spi == 0)

    # ------------------------------------------------------------------------------ insert
    def insert(self, segs: list[QueuedSegment], amp_obs: np.ndarray, seq_no: int, timeout: float | None = None) -> bool:
        """Store one message's segments and their ``[n, amp_obs_dim]`` policy features (blocking while
        full). False if closed or timed out."""
        n = sum(s.steps for s in segs)
        t0 = time.monotonic()
        with self.cond:
            while not self.closed and not self._insert_allowed(n):
                left = None if timeout is None else timeout - (time.monotonic() - t0)
                if left is not None and left <= 0:
                    return False
                self.cond.wait(0.25 if left is None else min(left, 0.25))
            self.blocked["insert"] += time.monotonic() - t0
            if self.closed:
                return False
            for s in segs:
                s.seq_no = seq_no
                self.queue.append(s)
            self.amp.insert(torch.from_numpy(np.ascontiguousarray(amp_obs, dtype=np.float32)), self.rng)
            self.queue_transitions += n
            self.c["inserted_segments_total"] += len(segs)
            self.c["inserted_transitions_total"] += n
            self.c["amp_inserted_transitions"] += n
            self._mark()
            self.cond.notify_all()
        return True

    # ------------------------------------------------------------------------------ PPO
    def _drop_stale(self, learner: tuple[int, int], max_lag: int) -> int:
        kept, dropped = collections.deque(), 0
        for s in self.queue:
            lag = policy_lag(s.policy_version, learner)
            if lag is None or lag > max_lag:
                self.taken_seq[s.actor_id] = max(self.taken_seq.get(s.actor_id, 0), s.seq_no)
                dropped += 1
                self.queue_transitions -= s.steps
                self.c["stale_dropped_transitions_total"] += s.steps
            else:
                kept.append(s)
        self.queue = kept
        self.c["stale_dropped_segments_total"] += dropped
        return dropped

    def sample_ppo(self, min_transitions: int, learner: tuple[int, int], max_lag: int,
                   timeout: float) -> tuple[list[QueuedSegment], int] | None:
        """FIFO segments totalling >= ``min_transitions``, each handed out once; None on timeout."""
        t0 = time.monotonic()
        dropped = 0
        with self.cond:
            self.learner_version = learner
            while True:
                dropped += self._drop_stale(learner, max_lag)
                if self.queue_transitions >= min_transitions or self.closed:
                    break
                left = timeout - (time.monotonic() - t0)
                if left <= 0:
                    self.blocked["sample"] += time.monotonic() - t0
                    return None
                self.cond.wait(min(left, 0.25))
            self.blocked["sample"] += time.monotonic() - t0
            if self.closed and self.queue_transitions < min_transitions:
                return None
            out, got = [], 0
            while got < min_transitions:
                s = self.queue.popleft()
                self.queue_transitions -= s.steps
                got += s.steps
                key = (s.seq_no, s.env_index)
                last = self.last_consumed.get(s.actor_id)
                if last is not None and key <= last:
                    self.c["double_consumed_total"] += 1
                self.last_consumed[s.actor_id] = key
                self.taken_seq[s.actor_id] = max(self.taken_seq.get(s.actor_id, 0), key[0])
                lag = policy_lag(s.policy_version, learner)
                self.lag_sum += lag or 0
                self.lag_n += 1
                out.append(s)
            self.c["consumed_segments_total"] += len(out)
            self.c["consumed_transitions_total"] += got
            self._mark()
            self.cond.notify_all()
        return out, dropped

    # ------------------------------------------------------------------------------ AMP
    def sample_amp(self, n: int, timeout: float) -> tuple[np.ndarray, int] | None:
        """``[n, amp_dim]`` policy features, once the limiter allows ``n`` more samples, and how many
        policy transitions the table held beyond what the embedded trainer's D has at this round
        (``ahead``: the round's share of inserts, ``(samples so far + n) / samples_per_insert``, is the
        batches before the one the learner scores with this round's weights; more means the round may
        train on that batch, which the embedded D never does). None on timeout."""
        t0 = time.monotonic()
        with self.cond:
            while not self.closed and not (self.amp.size > 0 and self.c["amp_samples_total"] + n <= self._amp_allowance() + 1e-6):
                left = timeout - (time.monotonic() - t0)
                if left <= 0:
                    self.blocked["sample"] += time.monotonic() - t0
                    return None
                self.cond.wait(min(left, 0.25))
            if self.closed:
                return None
            x = self.amp.sample(n, self.rng, self.amp_recent_fraction).numpy()
            # (spi > 0 here: with spi 0 the allowance is 0 and no sample is ever handed out)
            due = (self.c["amp_samples_total"] + n) / self.spi
            ahead = max(0, int(round(self.c["amp_inserted_transitions"] - due)))
            self.c["amp_samples_total"] += n
            if ahead:
                self.c["amp_rounds_ahead_total"] += 1
                self.c["amp_ahead_transitions_total"] += ahead
            self.blocked["sample"] += time.monotonic() - t0
            self.cond.notify_all()
        return x, ahead

    # ------------------------------------------------------------------------------ info
    def count(self, key: str, n: int = 1) -> None:
        with self.cond:
            self.c[key] += n

    def _mark(self) -> None:
        self._rates.append((time.monotonic(), self.c["inserted_transitions_total"], self.c["consumed_transitions_total"]))

    def rates(self) -> tuple[float, float]:
        if len(self._rates) < 2:
            return 0.0, 0.0
        (t0, i0, c0), (t1, i1, c1) = self._rates[0], self._rates[-1]
        dt = max(t1 - t0, 1e-9)
        return (i1 - i0) / dt, (c1 - c0) / dt

    def close(self) -> None:
        with self.cond:
            self.closed = True
            self.cond.notify_all()
