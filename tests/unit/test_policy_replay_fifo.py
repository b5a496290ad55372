"""The policy-feature replay's FIFO mode (issue 19: recency-biased negatives) and its size in iterations."""

from __future__ import annotations

import numpy as np
import torch

from amprl.algo.amp import PolicyFeatureReplay, replay_capacity
from amprl.config import Config


def rows(*values) -> torch.Tensor:
    return torch.tensor([[float(v), -float(v)] for v in values])


def held(buf: PolicyFeatureReplay) -> set[float]:
    return {float(x) for x in buf.data[: buf.size, 0]}


def test_a_full_fifo_replay_holds_exactly_the_newest_capacity_samples_and_draws_no_randomness():
    buf = PolicyFeatureReplay(10, 2, keep_prob=0.01, fifo=True)
    rng = np.random.default_rng(0)
    buf.insert(rows(*range(10)), rng)
    state = rng.bit_generator.state
    buf.insert(rows(*range(10, 15)), rng)
    assert held(buf) == set(map(float, range(5, 15))) and buf.size == 10
    buf.insert(rows(*range(15, 40)), rng)  # more than the capacity at once: its newest 10
    assert held(buf) == set(map(float, range(30, 40)))
    assert rng.bit_generator.state == state  # (the keep-prob mode draws here; fifo does not)


def test_the_random_overwrite_mode_is_unchanged_and_keeps_old_samples():
    buf = PolicyFeatureReplay(10, 2, keep_prob=0.5)
    rng = np.random.default_rng(0)
    buf.insert(rows(*range(10)), rng)
    buf.insert(rows(*range(10, 40)), rng)
    assert held(buf) & set(map(float, range(10)))  # some of the first samples survive 30 newer ones


def test_a_fifo_replay_resumed_from_its_state_dict_goes_on_exactly():
    a = PolicyFeatureReplay(8, 2, keep_prob=1.0, recent_capacity=4, fifo=True)
    rng_a = np.random.default_rng(1)
    for k in range(3):
        a.insert(rows(*range(5 * k, 5 * k + 5)), rng_a)
    b = PolicyFeatureReplay(8, 2, keep_prob=1.0, recent_capacity=4, fifo=True)
    b.load_state_dict({k: (v.clone() if torch.is_tensor(v) else v) for k, v in a.state_dict().items()})
    rng_b = np.random.default_rng(1)
    rng_b.bit_generator.state = rng_a.bit_generator.state
    for buf, rng in ((a, rng_a), (b, rng_b)):
        buf.insert(rows(100, 101, 102), rng)
    assert torch.equal(a.data, b.data) and a.head == b.head
    assert torch.equal(a.sample(16, rng_a, 0.5), b.sample(16, rng_b, 0.5))


def test_the_replay_size_in_iterations_is_that_many_batches():
    cfg = Config.load(None, ["env.num_envs=8", "train.steps_per_iteration=32", "amp.replay_iterations=25"])
    assert replay_capacity(cfg) == 25 * 8 * 32
    assert replay_capacity(Config.load(None, ["amp.replay_size=1234"])) == 1234


def test_both_drivers_build_the_fifo_replay_the_config_asks_for(tmp_path):
    import uuid

    from amprl.train import Trainer
    from cluster.store import Store
    from replay.server import ReplayService
    from tests.integration.cluster_procs import REDIS_URL

    sets = ["env.num_envs=4", "train.steps_per_iteration=8", "ppo.hidden=[32]", "amp.hidden=[32]",
            "amp.replay_fifo=true", "amp.replay_iterations=1"]
    cfg = Config.load(None, sets)
    tr = Trainer(cfg, tmp_path)
    assert tr.replay.fifo and tr.replay.capacity == 32
    tr.train_iteration()
    tr.train_iteration()  # the replay now holds exactly the second rollout's features (the newest batch)
    as_set = lambda t: {tuple(r) for r in t.tolist()}  # noqa: E731
    assert as_set(tr.replay.data[: tr.replay.size]) == as_set(tr.replay.newest(32))
    store = Store(REDIS_URL, f"test-fifo-{uuid.uuid4().hex[:6]}")
    try:
        service = ReplayService(Config.load(None, sets), store)
        assert service.tables.amp.fifo and service.tables.amp.capacity == 32
    finally:
        store.clear_run()
