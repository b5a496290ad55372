"""The learner's scoring order against a real Redis: each batch is scored by the D round that has not
trained on it (the embedded order), whatever rounds the discriminator has published since."""

from __future__ import annotations

import uuid

import torch

from amprl.algo.agent import AMPAgent
from amprl.config import Config
from tests.integration.cluster_procs import REDIS_URL, TINY


def test_scoring_round_is_the_newest_that_has_not_trained_on_the_batch():
    assert AMPAgent.scoring_disc_round(iteration=0, newest_round=3) == 0  # D ran ahead: its round 0 scores
    assert AMPAgent.scoring_disc_round(iteration=4, newest_round=4) == 4
    assert AMPAgent.scoring_disc_round(iteration=7, newest_round=2) == 2  # D behind: used as it is


def test_the_learner_scores_batch_i_with_d_round_i_even_when_d_published_later_rounds(tmp_path):
    from cluster.store import Store
    from learner.service import Learner

    store = Store(REDIS_URL, f"test-scoring-{uuid.uuid4().hex[:8]}")
    try:
        learner = Learner(Config.load(None, TINY), tmp_path, store)
        rounds = {}
        for r in range(4):  # rounds 0..3, each with weights of its own
            state = {k: torch.full_like(v, float(r)) for k, v in learner.disc.state_dict().items()}
            rounds[r] = state
            store.publish("disc", (0, r), state)
        for iteration, expected in ((0, 0), (2, 2), (3, 3), (6, 3)):
            learner.iteration = iteration
            learner.refresh_disc()
            assert learner.disc_version == (0, expected), iteration
            w = next(iter(learner.disc.state_dict().values()))
            assert torch.all(w == float(expected)), iteration  # those weights, not the newest
    finally:
        store.clear_run()


def test_a_batch_whose_unseen_d_has_expired_is_scored_by_the_newest_and_the_fallback_is_counted(tmp_path):
    from cluster.store import Store
    from learner.service import Learner

    store = Store(REDIS_URL, f"test-fallback-{uuid.uuid4().hex[:8]}")
    try:
        learner = Learner(Config.load(None, TINY), tmp_path, store)
        for r in range(3):
            store.publish("disc", (0, r), {k: torch.full_like(v, float(r)) for k, v in learner.disc.state_dict().items()})
        learner.iteration = 1
        learner.refresh_disc()
        assert learner.disc_version == (0, 1) and not learner.scoring_fallback
        store.r.delete(store.key("weights", "disc", 0, 1))  # round 1 expired (its TTL)
        learner.disc_version = None
        learner.refresh_disc()
        assert learner.disc_version == (0, 2)  # the newest, which may have trained on this batch …
        assert learner.scoring_fallback and learner.scoring_fallbacks == 1  # … and the row will say so
        learner.scoring_fallback = False
        learner.iteration = 2
        learner.refresh_disc()
        assert learner.disc_version == (0, 2) and not learner.scoring_fallback and learner.scoring_fallbacks == 1
    finally:
        store.clear_run()
