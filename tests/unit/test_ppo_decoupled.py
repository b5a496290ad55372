"""Decoupled PPO for lagged data (the service's max_policy_lag >= 1): the ratio is clipped around the
learner's current policy and each sample is weighted by π_prox/π_behaviour, truncated."""

import copy
import math

import torch

from amprl.algo.ppo import add_proximal_log_probs, ppo_update
from amprl.config import PPOConfig
from tests.unit.test_ppo_core import _bandit


def _run(policy, value, batch, cfg):
    policy, value = copy.deepcopy(policy), copy.deepcopy(value)
    popt = torch.optim.SGD(policy.parameters(), lr=1e-2)  # (not Adam: it would hide a scaled gradient)
    vopt = torch.optim.SGD(value.parameters(), lr=1e-2)
    m = ppo_update(policy, value, popt, vopt, batch, cfg, torch.Generator().manual_seed(1))
    return m, torch.cat([p.detach().flatten() for p in policy.parameters()])


def test_fresh_samples_keep_the_standard_objective_bit_for_bit():
    policy, _, batch = _bandit()
    out = add_proximal_log_probs(policy, batch, torch.zeros(len(batch["obs"]), dtype=torch.long))
    assert "prox_log_probs" not in out and out is batch
    mixed = add_proximal_log_probs(policy, {**batch, "log_probs": batch["log_probs"] - 1.0},
                                   torch.tensor([0, 1]).repeat(len(batch["obs"]) // 2))
    assert torch.equal(mixed["prox_log_probs"][0::2], batch["log_probs"][0::2] - 1.0)  # lag 0: behaviour
    torch.testing.assert_close(mixed["prox_log_probs"][1::2], batch["log_probs"][1::2])  # lag 1: current policy


def test_lagged_samples_are_clipped_around_the_current_policy_not_the_stale_one():
    """Behaviour log-probs 3 nats below the current policy's: the standard ratio starts at e^3, far
    outside the clip band (most gradient lost); the decoupled one starts at 1, and with the weight
    truncated at 1 it is exactly standard PPO anchored at the current policy."""
    policy, value, batch = _bandit()
    cfg = PPOConfig(epochs=1, minibatch_size=256, normalize_advantages=False, max_grad_norm=1e9)
    stale = {**batch, "log_probs": batch["log_probs"] - 3.0}
    lag = torch.ones(len(batch["obs"]), dtype=torch.long)
    m_std, _ = _run(policy, value, stale, cfg)
    m_dec, w_dec = _run(policy, value, add_proximal_log_probs(policy, stale, lag), cfg)
    m_ref, w_ref = _run(policy, value, batch, cfg)  # on-policy data from the current policy
    assert m_std["clip_fraction"] > 0.9 and m_dec["clip_fraction"] == m_ref["clip_fraction"] < m_std["clip_fraction"] / 3
    torch.testing.assert_close(w_dec, w_ref)


def test_the_off_policy_weight_scales_each_samples_surrogate_and_is_truncated():
    policy, value, batch = _bandit()
    cfg = PPOConfig(epochs=1, minibatch_size=4096, normalize_advantages=False, max_grad_norm=1e9)
    lag = torch.ones(len(batch["obs"]), dtype=torch.long)
    likelier = {**batch, "log_probs": batch["log_probs"] + math.log(2.0)}  # behaviour twice as likely: w = 1/2
    _, w_half = _run(policy, value, add_proximal_log_probs(policy, likelier, lag), cfg)
    _, w_ref = _run(policy, value, {**batch, "advantages": batch["advantages"] / 2}, cfg)
    torch.testing.assert_close(w_half, w_ref)
    _, w_unweighted = _run(policy, value, batch, cfg)
    assert not torch.allclose(w_half, w_unweighted)
    loose = PPOConfig(epochs=1, minibatch_size=4096, normalize_advantages=False, max_grad_norm=1e9,
                      off_policy_weight_clip=4.0)
    rarer = {**batch, "log_probs": batch["log_probs"] - math.log(3.0)}  # w = 3: kept under clip 4, cut to 1 by default
    _, w3 = _run(policy, value, add_proximal_log_probs(policy, rarer, lag), loose)
    _, w_ref3 = _run(policy, value, {**batch, "advantages": batch["advantages"] * 3}, loose)
    torch.testing.assert_close(w3, w_ref3)
