"""PPO: the clipped surrogate against its common wrong forms, and ``ppo_update`` as a whole."""

import math

import pytest
import torch

from amprl.algo.ppo import clipped_surrogate_loss, ppo_update
from amprl.config import PPOConfig
from amprl.nn.models import GaussianPolicy, ValueNet, gaussian_log_prob

# (ratio, advantage, min(ρA, clip(ρ)A)) with ε = 0.2. The negative-advantage rows outside the clip
# band are where max(...), clip(ρ)·A alone and min(ρ, clip(ρ))·A give other numbers.
CASES = [
    (0.5, -1.0, -0.8),   # ρ below the band, A < 0: the clipped term is the smaller one
    (1.5, -1.0, -1.5),   # ρ above the band, A < 0: the unclipped term is smaller (no clipping!)
    (1.5, 1.0, 1.2),     # ρ above the band, A > 0: clipped
    (0.5, 1.0, 0.5),     # ρ below the band, A > 0: unclipped
    (1.1, -2.0, -2.2),   # inside the band
]


@pytest.mark.parametrize("ratio,adv,objective", CASES)
def test_clipped_surrogate_matches_min_of_unclipped_and_clipped(ratio, adv, objective):
    loss = clipped_surrogate_loss(torch.tensor([ratio]), torch.tensor([adv]), 0.2)
    assert loss.item() == pytest.approx(-objective)


@pytest.mark.parametrize("ratio,adv,flows", [(1.5, 1.0, False), (0.5, -1.0, False), (1.5, -1.0, True),
                                             (0.5, 1.0, True), (1.1, 1.0, True)])
def test_clipped_surrogate_gradient_stops_only_where_the_clip_is_active(ratio, adv, flows):
    r = torch.tensor([ratio], requires_grad=True)
    clipped_surrogate_loss(r, torch.tensor([adv]), 0.2).backward()
    assert (r.grad.abs().item() > 0) == flows
    if flows:
        assert r.grad.item() == pytest.approx(-adv)


def test_gaussian_log_prob_matches_torch_distributions():
    g = torch.Generator().manual_seed(0)
    mu, act = torch.randn(7, 4, generator=g), torch.randn(7, 4, generator=g)
    log_std = torch.tensor([-1.0, 0.0, 0.5, -2.9])
    expect = torch.distributions.Normal(mu, log_std.exp()).log_prob(act).sum(-1)
    torch.testing.assert_close(gaussian_log_prob(mu, log_std, act), expect)


def _bandit(seed=0, n=2048):
    """A one-step bandit: obs random, 1-D action, advantage = how far the action is above the mean."""
    torch.manual_seed(seed)
    policy = GaussianPolicy(3, 1, hidden=(16,), log_std=math.log(0.3))
    value = ValueNet(3, hidden=(16,), obs_norm=policy.obs_norm)
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, 3, generator=g)
    policy.obs_norm.update(obs)
    with torch.no_grad():
        act, logp = policy.act(obs, g)
        adv = (act - policy.mean(obs)).squeeze(-1)
    batch = {"obs": obs, "actions": act, "log_probs": logp, "advantages": adv, "returns": torch.full((n,), 3.0)}
    return policy, value, batch


def test_ppo_update_moves_the_policy_towards_positive_advantages_and_the_value_to_its_targets():
    policy, value, batch = _bandit()
    cfg = PPOConfig(epochs=4, minibatch_size=256, policy_lr=3e-3, value_lr=2e-2, bound_loss_weight=0.0)
    opt_p = torch.optim.Adam(policy.mean_net.parameters(), lr=cfg.policy_lr)
    opt_v = torch.optim.Adam(value.net.parameters(), lr=cfg.value_lr)
    with torch.no_grad():
        mean_before = policy.mean(batch["obs"]).mean().item()
        v_err_before = ((value(batch["obs"]) - 3.0) ** 2).mean().item()
    m = ppo_update(policy, value, opt_p, opt_v, batch, cfg, torch.Generator().manual_seed(1))
    with torch.no_grad():
        mean_after = policy.mean(batch["obs"]).mean().item()
        v_err_after = ((value(batch["obs"]) - 3.0) ** 2).mean().item()
    assert mean_after > mean_before + 0.05  # more probable: the actions with positive advantage
    assert v_err_after < 0.5 * v_err_before
    assert 0.0 < m["clip_fraction"] < 1.0 and m["approx_kl"] > 0.0
    assert set(m) == {"policy_loss", "value_loss", "bound_loss", "clip_fraction", "approx_kl"}


def test_ppo_update_on_its_own_rollout_starts_at_ratio_one(monkeypatch):
    import amprl.algo.ppo as ppo

    policy, value, batch = _bandit()
    ratios = []
    real = ppo.clipped_surrogate_loss
    monkeypatch.setattr(ppo, "clipped_surrogate_loss", lambda r, a, c: ratios.append(r.detach().clone()) or real(r, a, c))
    cfg = PPOConfig(epochs=1, minibatch_size=512)
    ppo_update(policy, value, torch.optim.Adam(policy.mean_net.parameters()), torch.optim.Adam(value.net.parameters()),
               batch, cfg, torch.Generator().manual_seed(0))
    torch.testing.assert_close(ratios[0], torch.ones_like(ratios[0]), atol=1e-5, rtol=0)
    assert (ratios[-1] - 1).abs().max() > 1e-3  # later minibatches see an updated policy


def test_action_bound_loss_penalises_only_means_outside_the_range():
    from amprl.algo.ppo import action_bound_loss

    mu = torch.tensor([[1.5, -0.2], [-3.0, 0.0], [0.99, -0.99]])
    assert action_bound_loss(mu).item() == pytest.approx((0.25 + 4.0 + 0.0) / 3)
