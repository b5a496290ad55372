"""D's policy-feature replay as the config asks for it: its size in iterations, and one construction for both drivers."""

from __future__ import annotations

import numpy as np
import torch

from amprl.algo.amp import PolicyFeatureReplay, replay_capacity
from amprl.config import Config


def test_a_full_replay_overwrites_random_old_samples_and_keeps_old_ones():
    buf = PolicyFeatureReplay(10, 2, keep_prob=0.5)
    rng = np.random.default_rng(0)
    buf.insert(torch.tensor([[float(v), -float(v)] for v in range(10)]), rng)
    buf.insert(torch.tensor([[float(v), -float(v)] for v in range(10, 30)]), rng)
    held = {float(x) for x in buf.data[: buf.size, 0]}
    assert buf.size == 10 and held & set(range(10)) and held & set(range(10, 30))


def test_the_replay_size_in_iterations_is_that_many_batches():
    cfg = Config.load(None, ["env.num_envs=8", "train.steps_per_iteration=32", "amp.replay_iterations=25"])
    assert replay_capacity(cfg) == 25 * 8 * 32
    assert replay_capacity(Config.load(None, ["amp.replay_size=1234"])) == 1234


def test_both_drivers_build_the_replay_the_config_asks_for(tmp_path):
    import uuid

    from amprl.train import Trainer
    from cluster.store import Store
    from replay.server import ReplayService
    from tests.integration.cluster_procs import REDIS_URL

    sets = ["env.num_envs=4", "train.steps_per_iteration=8", "ppo.hidden=[32]", "amp.hidden=[32]",
            "amp.replay_keep_prob=0.25", "amp.replay_iterations=3"]
    tr = Trainer(Config.load(None, sets), tmp_path)
    store = Store(REDIS_URL, f"test-replay-{uuid.uuid4().hex[:6]}")
    try:
        amp = ReplayService(Config.load(None, sets), store).tables.amp
        for buf in (tr.replay, amp):
            assert (buf.capacity, buf.keep_prob, len(buf.recent)) == (3 * 32, 0.25, 32)
    finally:
        store.clear_run()
