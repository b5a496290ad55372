"""Issue 19, part 2: the episode-length curriculum, the per-task discount and style termination."""

import numpy as np
import pytest

from amprl.checkpoint import load_checkpoint
from amprl.config import TASK_DISCOUNT, Config
from amprl.env.curriculum import time_limit, trained_samples
from amprl.errors import ConfigError
from amprl.train import Trainer
from tests.unit.test_training_wiring import TINY


def test_time_limit_grows_linearly_from_start_to_the_full_limit_and_stays_there():
    e = Config.load(overrides=["env.episode_steps=300", "env.episode_steps_start=15",
                               "env.episode_anneal_samples=1000"]).env
    assert [time_limit(e, s) for s in (0, 500, 999, 1000, 10**9)] == [15, 158, 300, 300, 300]
    assert time_limit(Config().env, 0) == 300  # no curriculum: the full limit from the start


def test_curriculum_start_above_the_limit_is_refused_with_both_names():
    with pytest.raises(ConfigError, match="episode_steps_start .400. must not exceed env.episode_steps .300."):
        Config.load(overrides=["env.episode_steps_start=400"])


def test_trained_samples_counts_learner_batches_of_the_policy_version():
    cfg = Config.load(overrides=["env.num_envs=8", "train.steps_per_iteration=16"])
    assert trained_samples(cfg, 0) == 0 and trained_samples(cfg, 3) == 3 * 8 * 16


def test_embedded_trainer_truncates_at_the_curriculum_limit_and_logs_it(tmp_path):
    # 4 envs × 8 steps = 32 samples per iteration; the limit goes 3 → 6 steps over 64 samples
    tr = Trainer(Config.load(overrides=TINY + ["env.episode_steps=6", "env.episode_steps_start=3",
                                               "env.episode_anneal_samples=64", "env.early_termination=false"]), tmp_path)
    limits, lengths = [], []
    for _ in range(3):
        m = tr.train_iteration()
        limits.append(m["time_limit"])
        lengths.append(m["episode_length"])
    assert limits == [3, 4, 6]
    assert lengths[0] <= 3 and max(lengths) <= 6
    r = tr.collect()  # truncations (not terminations) at the limit: they bootstrap
    assert r.truncated.any() and not r.terminated.any()


def test_discount_defaults_per_task_and_an_explicit_one_wins():
    assert Config().ppo.gamma == TASK_DISCOUNT["style"]
    assert Config.load(overrides=["task.name=heading"]).ppo.gamma == TASK_DISCOUNT["heading"] == 0.99
    assert Config.load(overrides=["ppo.gamma=0.9", "task.name=heading"]).ppo.gamma == 0.9
    # the resolved value is what the run folder's config.yaml states
    assert "gamma: " + str(TASK_DISCOUNT["style"]) in Config().to_yaml()


def test_style_termination_ends_episodes_whose_style_reward_stays_low(tmp_path):
    # a threshold above any LSGAN reward (≤ amp.style_reward_scale, 2): every episode ends after exactly K low steps
    tr = Trainer(Config.load(overrides=TINY + ["amp.style_termination_reward=2.5", "amp.style_termination_steps=3",
                                               "env.early_termination=false"]), tmp_path)
    r = tr.collect()
    term = r.terminated.numpy()
    assert term.any()
    first = term.argmax(axis=0)
    assert (first == 2).all()  # steps 0, 1, 2 low → the third step ends each episode
    assert np.array_equal(r.episodes["length"][: len(first)], np.full(len(first), 3))
    # the row counts them; a threshold of 0 never fires
    assert tr.train_iteration()["style_terminations"] > 0
    tr0 = Trainer(Config.load(overrides=TINY + ["amp.style_termination_reward=0.0", "env.early_termination=false"]),
                  tmp_path / "b")
    assert not tr0.collect().terminated.any()


def test_style_termination_streak_survives_a_checkpoint(tmp_path):
    cfg = Config.load(overrides=TINY + ["amp.style_termination_reward=2.5", "amp.style_termination_steps=5",
                                        "train.steps_per_iteration=3", "env.early_termination=false"])
    tr = Trainer(cfg, tmp_path)
    tr.train_iteration()
    assert (tr.terminator.low_steps == 3).all()
    tr2 = Trainer(cfg, tmp_path)
    tr2.load_state_dict(load_checkpoint(tr.save()))
    assert (tr2.terminator.low_steps == 3).all()
    assert tr2.collect().terminated.numpy().argmax(axis=0).tolist() == [1] * 4  # 3 + 2 low steps → step 1 ends
