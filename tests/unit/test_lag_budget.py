"""The actor's lag budget (amprl.algo.lag.LagBudget): pure, so every rule is checked with explicit times."""

from __future__ import annotations

from amprl.algo.lag import Decision, LagBudget, policy_lag


def budget(max_lag: int = 0, give_up: float = 15.0) -> LagBudget:
    b = LagBudget(max_lag, give_up)
    b.start(0.0)
    return b


def test_without_a_version_the_actor_waits_for_one():
    assert budget().decide(busy=False, head=None, now=0.0) is Decision.WAIT_VERSION


def test_lag_zero_collects_one_rollout_per_version_and_waits_for_the_learner_to_take_it():
    b = budget(0)
    assert b.on_version((0, 0))
    assert b.decide(False, (0, 0), 0.1) is Decision.COLLECT
    b.on_collected(last_seq=3, now=1.0, rollout_seconds=1.0)
    # queued and not taken: collecting now would give lag 1 when the learner takes it
    assert b.decide(False, (0, 0), 1.1) is Decision.WAIT_VERSION  # (one rollout used this version already)
    b.on_taken(3, now=1.5)
    assert not b.queued
    assert b.decide(True, (0, 0), 1.6) is Decision.WAIT_VERSION
    assert b.on_version((0, 1)) and b.used == 0
    assert b.decide(False, (0, 1), 1.7) is Decision.COLLECT


def test_a_learner_mid_update_counts_as_one_update_of_lag():
    b = budget(1)
    b.on_version((0, 0))
    b.on_collected(1, now=1.0, rollout_seconds=1.0)
    # one rollout queued: another would be taken one update later (lag 1): within the budget...
    assert b.decide(busy=False, head=(0, 0), now=1.1) is Decision.COLLECT
    # ...unless the learner is mid-update: then it would be two updates old
    assert b.decide(busy=True, head=(0, 0), now=1.1) is Decision.WAIT_CONSUMED
    b.on_collected(2, now=2.0, rollout_seconds=0.8)
    b.on_taken(2, now=2.1)
    assert b.used == 2 and not b.queued
    assert b.decide(busy=False, head=(1, 0), now=2.2) is Decision.WAIT_VERSION  # max_lag + 1 rollouts used it


def test_a_starving_batch_gets_another_rollout_of_the_same_version_after_two_rollout_times():
    b = budget(0)
    b.on_version((0, 4))
    b.on_collected(7, now=10.0, rollout_seconds=1.0)
    assert b.decide(busy=False, head=(0, 4), now=11.9) is not Decision.COLLECT
    assert b.decide(busy=False, head=(0, 4), now=12.1) is Decision.COLLECT  # idle at our version, 2 rollout-times
    assert b.decide(busy=True, head=(0, 4), now=12.1) is not Decision.COLLECT  # not while it updates
    assert b.decide(busy=False, head=(0, 5), now=12.1) is not Decision.COLLECT  # not when it moved on
    assert b.decide(busy=False, head=None, now=12.1) is Decision.COLLECT  # Redis lost the pointer: still ours


def test_a_rollout_never_taken_is_given_up_after_give_up_seconds():
    b = budget(0, give_up=15.0)
    b.on_version((0, 0))
    b.on_collected(5, now=0.0, rollout_seconds=1.0)
    assert b.on_taken(0, now=14.9) is None and list(b.queued) == [5]
    assert b.on_taken(0, now=15.1) == 5 and not b.queued


def test_messages_are_taken_through_a_seq_no_in_order():
    b = budget(3)
    b.on_version((0, 0))
    for seq in (2, 4, 6):
        b.on_collected(seq, now=0.0, rollout_seconds=0.1)
    b.on_taken(4, now=0.5)
    assert list(b.queued) == [6]


def test_policy_lag_is_updates_behind_and_none_for_a_lost_policy():
    assert policy_lag((0, 3), (0, 5)) == 2
    assert policy_lag((1, 2), (1, 2)) == 0
    assert policy_lag((0, 6), (1, 5)) is None  # a version the restarted learner never had
    assert policy_lag((2, 0), (1, 5)) is None  # a future incarnation
    assert policy_lag((0, 0), (1, 0)) == 0  # the first version of every incarnation: the same seeded weights
