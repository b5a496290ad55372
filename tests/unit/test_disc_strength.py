"""Issue 19, part 3: D strength on the unseen batch — the monitor, its warning and the metrics row."""

import math

import pytest
import torch

from amprl.algo.health import StepSizeController, StrengthMonitor
from amprl.config import Config
from amprl.errors import ConfigError
from amprl.train import Trainer
from tests.unit.test_training_wiring import TINY


def test_strength_state_turns_on_after_patience_on_either_side_and_off_inside_the_band(caplog):
    m = StrengthMonitor((0.3, 0.95), patience=3)
    with caplog.at_level("WARNING", logger="amprl"):
        assert [m.update(0.99) for _ in range(4)] == [0, 0, 1, 1]
        assert m.update(0.5) == 0
        assert [m.update(0.1) for _ in range(3)] == [0, 0, -1]
    texts = [r.getMessage() for r in caplog.records]
    assert len(texts) == 2
    assert "above 0.95" in texts[0] and "amp.learning_rate" in texts[0]
    assert "below 0.30" in texts[1] and "amp.current_batch_fraction" in texts[1]


def test_a_streak_that_changes_side_starts_again():
    m = StrengthMonitor((0.3, 0.95), patience=2)
    assert [m.update(x) for x in (0.99, 0.1, 0.99, 0.1)] == [0, 0, 0, 0]
    assert m.update(0.1) == -1


def test_band_must_be_ordered():
    with pytest.raises(ConfigError, match="unseen_accuracy_band"):
        Config.load(overrides=["amp.unseen_accuracy_band=[0.9, 0.3]"])


def test_trainer_row_reports_the_style_reward_spread_and_the_strength_state(tmp_path):
    tr = Trainer(Config.load(overrides=TINY + ["amp.strength_patience=1", "amp.unseen_accuracy_band=[0.0, 0.0001]"]),
                 tmp_path)
    m = tr.train_iteration()
    assert m["style_reward_std"] > 0
    assert m["unseen_strength_state"] == (1 if m["unseen_policy_accuracy"] > 0.0001 else 0)
    c = tr.state_dict()["counters"]
    assert c["strength_state"] == m["unseen_strength_state"]
    assert 0 <= m["style_reward_zero_fraction"] <= 1


def test_the_row_counts_the_transitions_whose_style_reward_is_saturated_at_zero(tmp_path):
    """LSGAN clips r_S at 0 where D <= -1: a D pushed far negative on some policy samples shows as their share."""
    tr = Trainer(Config.load(overrides=TINY), tmp_path)
    h = tr.agent.strength_health(torch.tensor([0.0, 0.0, 0.0, 0.4, 1.0]), 0.5)
    assert h["style_reward_zero_fraction"] == pytest.approx(0.6)
    with torch.no_grad():  # D = -5 everywhere: every transition saturated
        tr.disc.logit_layer.weight.zero_()
        tr.disc.logit_layer.bias.fill_(-5.0)
    assert tr.train_iteration()["style_reward_zero_fraction"] == 1.0


# ------------------------------------------------------------------ steering D's step size (amp.target_policy_accuracy)
class _ConstantD(torch.nn.Module):
    """A D whose output on every sample is ``value`` (policy: D < 0)."""

    def __init__(self, value: float):
        super().__init__()
        self.value = value

    def forward(self, x):
        return torch.full((len(x), 1), self.value)


def _opt(lr=1e-5):
    return torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=lr)


def test_step_size_shrinks_while_d_separates_the_policy_grows_while_it_does_not_and_stays_in_bounds():
    ctl = StepSizeController(target=0.8, rate=0.1, bounds=(0.5, 2.0), base_lr=1e-5)
    opt, pol = _opt(), torch.zeros(64, 3)
    rates = []
    for _ in range(3):  # D calls every policy sample policy: accuracy 1 > 0.8
        assert ctl.before_round(_ConstantD(-1.0), pol, opt)["disc_pre_round_policy_accuracy"] == 1.0
        rates.append(opt.param_groups[0]["lr"])
    assert rates == pytest.approx([1e-5 * math.exp(-0.1 * k) for k in (1, 2, 3)])
    for _ in range(20):  # down to the lower bound, no further
        ctl.before_round(_ConstantD(-1.0), pol, opt)
    assert opt.param_groups[0]["lr"] == pytest.approx(0.5e-5)
    for _ in range(40):  # D calls the policy reference: accuracy 0 < 0.8 → up to the upper bound
        ctl.before_round(_ConstantD(1.0), pol, opt)
    assert opt.param_groups[0]["lr"] == pytest.approx(2e-5)


def test_steered_step_size_is_in_every_d_rounds_metrics_and_survives_a_checkpoint(tmp_path):
    sets = TINY + ["amp.target_policy_accuracy=0.01", "amp.lr_adapt_rate=0.5"]
    tr = Trainer(Config.load(overrides=sets), tmp_path / "a")
    base = tr.cfg.amp.learning_rate
    rows = [tr.train_iteration() for _ in range(2)]
    # a fresh D classifies far more than 1 % of the policy samples as policy: the step size falls each round
    assert all(r["disc_pre_round_policy_accuracy"] > 0.01 for r in rows)
    assert [r["disc_learning_rate"] for r in rows] == pytest.approx([base * math.exp(-0.5), base * math.exp(-1.0)])
    from amprl.checkpoint import load_checkpoint

    again = Trainer(Config.load(overrides=sets), tmp_path / "b")
    again.load_state_dict(load_checkpoint(tr.save()))
    assert again.agent.disc_opt.param_groups[0]["lr"] == pytest.approx(base * math.exp(-1.0))
    assert again.train_iteration()["disc_learning_rate"] == pytest.approx(base * math.exp(-1.5))
    off = Trainer(Config.load(overrides=TINY), tmp_path / "c")  # off by default: the configured rate, every round
    assert off.train_iteration()["disc_learning_rate"] == off.cfg.amp.learning_rate


def test_step_size_bounds_must_bracket_one():
    with pytest.raises(ConfigError, match="lr_scale_bounds"):
        Config.load(overrides=["amp.lr_scale_bounds=[2.0, 10.0]"])
