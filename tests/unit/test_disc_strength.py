"""D strength on the unseen batch — the monitor, its warnings and the metrics row."""


import pytest
import torch

from amprl.algo.health import StrengthMonitor
from amprl.config import Config
from amprl.errors import ConfigError
from amprl.train import Trainer
from tests.unit.test_training_wiring import TINY


def test_strength_state_turns_on_after_patience_on_either_side_and_off_inside_the_band(caplog):
    m = StrengthMonitor((0.3, 0.95), patience=3)
    with caplog.at_level("WARNING", logger="amprl"):
        assert [m.update(0.99, 0.8) for _ in range(4)] == [0, 0, 1, 1]
        assert m.update(0.5, 0.8) == 0
        assert [m.update(0.1, 0.0) for _ in range(3)] == [0, 0, -1]
    texts = [r.getMessage() for r in caplog.records]
    assert len(texts) == 2
    assert "too strong" in texts[0] and "above 0.95" in texts[0] and "80%" in texts[0]
    assert "amp.grad_penalty" in texts[0]
    assert "below 0.30" in texts[1] and "amp.current_batch_fraction" in texts[1]


def test_a_d_that_separates_the_policy_without_clipping_its_style_reward_is_not_too_strong(caplog):
    """The defaults' D: unseen accuracy 0.99 with the style reward 0 on almost none of the batch (the dog's pace,
    2026-12-24) is no state and no warning; the same accuracy with the reward clipped on most of the batch is."""
    m = StrengthMonitor((0.3, 0.95), patience=2)
    with caplog.at_level("WARNING", logger="amprl"):
        assert [m.update(0.99, 0.001) for _ in range(5)] == [0] * 5
        assert [m.update(0.99, 0.4), m.update(0.99, 0.5)] == [0, 0]  # not over half
        assert [m.update(0.99, 0.6), m.update(0.99, 0.6)] == [0, 1]
        assert m.update(0.9, 0.9) == 0  # clipped, but D inside the band: saturation by its own margin, not strength
    assert len(caplog.records) == 1


def test_a_streak_that_changes_side_starts_again():
    m = StrengthMonitor((0.3, 0.95), patience=2)
    assert [m.update(x, z) for x, z in ((0.99, 0.9), (0.1, 0.0), (0.99, 0.9), (0.1, 0.0))] == [0, 0, 0, 0]
    assert m.update(0.1, 0.0) == -1


def test_band_must_be_ordered():
    with pytest.raises(ConfigError, match="unseen_accuracy_band"):
        Config.load(overrides=["amp.unseen_accuracy_band=[0.9, 0.3]"])


def test_trainer_row_reports_the_style_reward_spread_and_the_strength_state(tmp_path):
    """A D pushed to -5 on everything clips every style reward: too strong at once (patience 1), in the row and the
    checkpoint's counters; an untouched D over the same band is not (its rewards are not clipped)."""
    tr = Trainer(Config.load(overrides=TINY + ["amp.strength_patience=1"]), tmp_path / "clipped")
    with torch.no_grad():
        tr.disc.logit_layer.weight.zero_()
        tr.disc.logit_layer.bias.fill_(-5.0)
    m = tr.train_iteration()
    assert m["unseen_policy_accuracy"] == 1.0 and m["style_reward_zero_fraction"] == 1.0
    assert m["unseen_strength_state"] == 1 and tr.state_dict()["counters"]["strength_state"] == 1
    tr = Trainer(Config.load(overrides=TINY + ["amp.strength_patience=1", "amp.unseen_accuracy_band=[0.0, 0.0001]"]),
                 tmp_path / "fresh")
    m = tr.train_iteration()
    assert m["style_reward_std"] > 0 and m["style_reward_zero_fraction"] < 0.5
    assert m["unseen_strength_state"] == 0 and tr.state_dict()["counters"]["strength_state"] == 0


def test_the_row_counts_the_transitions_whose_style_reward_is_saturated_at_zero(tmp_path):
    """LSGAN clips r_S at 0 where D <= -1: a D pushed far negative on some policy samples shows as their share."""
    tr = Trainer(Config.load(overrides=TINY), tmp_path)
    h = tr.agent.strength_health(torch.tensor([0.0, 0.0, 0.0, 0.4, 1.0]), 0.5)
    assert h["style_reward_zero_fraction"] == pytest.approx(0.6)
    with torch.no_grad():  # D = -5 everywhere: every transition saturated
        tr.disc.logit_layer.weight.zero_()
        tr.disc.logit_layer.bias.fill_(-5.0)
    assert tr.train_iteration()["style_reward_zero_fraction"] == 1.0
