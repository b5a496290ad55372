"""The discriminator loss and style reward on cases where the classic bugs give different numbers.

A linear D hides most of them (its input gradient does not depend on the input or on whether the
penalty is differentiated), so these use a small non-linear D in float64 and check gradients,
not only loss values.
"""

import math

import numpy as np
import pytest
import torch

from amprl.algo.amp import disc_loss, style_reward
from amprl.config import AmpConfig
from amprl.nn.models import Discriminator

NO_REG = dict(logit_reg=0.0, weight_decay=0.0)


def nonlinear_d(dim=3, hidden=(6, 5), seed=0) -> Discriminator:
    torch.manual_seed(seed)
    d = Discriminator(dim, hidden=hidden).double()
    with torch.no_grad():
        for p in d.net.parameters():
            p.normal_(0.0, 0.8)
    rng = np.random.default_rng(seed)
    d.amp_norm.mean.copy_(torch.from_numpy(rng.normal(0, 1, dim)))
    d.amp_norm.var.copy_(torch.from_numpy(rng.uniform(0.5, 2.0, dim)))
    return d


def batches(dim=3, n=16, seed=1):
    g = torch.Generator().manual_seed(seed)
    ref = torch.randn(n, dim, generator=g, dtype=torch.float64) + 1.0
    pol = torch.randn(n, dim, generator=g, dtype=torch.float64) - 1.0
    return ref, pol


def input_grad_penalty(d: Discriminator, x: torch.Tensor) -> float:
    """E‖∇_z D(z)‖² at z = norm(x), computed independently with torch.func (per sample)."""
    z = d.amp_norm(x).detach()
    jac = torch.func.vmap(torch.func.jacrev(lambda zi: d.forward_normalized(zi[None])[0]))(z)
    return float((jac.detach() ** 2).sum(-1).mean())


def numeric_grad(fn, params, eps=1e-6):
    out = []
    for p in params:
        g = torch.zeros_like(p)
        flat = p.data.view(-1)
        for i in range(flat.numel()):
            old = flat[i].item()
            flat[i] = old + eps
            hi = fn()
            flat[i] = old - eps
            lo = fn()
            flat[i] = old
            g.view(-1)[i] = (hi - lo) / (2 * eps)
        out.append(g)
    return out


def test_gradient_penalty_is_taken_on_reference_samples_not_policy_samples():
    d = nonlinear_d()
    ref, pol = batches()
    _, m = disc_loss(d, ref, pol, AmpConfig(grad_penalty=10.0, **NO_REG))
    on_ref, on_pol = input_grad_penalty(d, ref), input_grad_penalty(d, pol)
    assert abs(on_ref - on_pol) > 0.1 * on_ref  # the case separates the two
    assert m["disc_grad_penalty"] == pytest.approx(on_ref, rel=1e-9)


def test_gradient_penalty_gradient_reaches_the_weights_of_every_layer():
    """Autograd's gradient of the full loss equals finite differences of its value: a penalty
    computed without ``create_graph`` has the right value but contributes no weight gradient."""
    d = nonlinear_d()
    ref, pol = batches()
    cfg = AmpConfig(grad_penalty=10.0, **NO_REG)
    params = [p for p in d.net.parameters()]
    d.zero_grad()
    loss, _ = disc_loss(d, ref, pol, cfg)
    loss.backward()
    auto = [p.grad.clone() for p in params]
    num = numeric_grad(lambda: disc_loss(d, ref, pol, cfg)[0].item(), params)
    for a, n in zip(auto, num):
        np.testing.assert_allclose(a.numpy(), n.numpy(), rtol=1e-5, atol=1e-7)
    # and the penalty's share of that gradient is not negligible (the check above has teeth)
    d.zero_grad()
    disc_loss(d, ref, pol, AmpConfig(grad_penalty=0.0, **NO_REG))[0].backward()
    gp_share = sum(float((a - p.grad).abs().sum()) for a, p in zip(auto, params))
    assert gp_share > 0.1 * sum(float(a.abs().sum()) for a in auto)


def test_logit_regularisation_is_on_the_last_layer_only():
    d = nonlinear_d()
    ref, pol = batches()
    base, _ = disc_loss(d, ref, pol, AmpConfig(grad_penalty=0.0, **NO_REG))
    reg, _ = disc_loss(d, ref, pol, AmpConfig(grad_penalty=0.0, logit_reg=0.3, weight_decay=0.0))
    last = float((d.net[-1].weight.detach() ** 2).sum())
    first = float((d.net[0].weight.detach() ** 2).sum())
    assert abs(last - first) > 0.5  # distinguishable
    assert reg.item() - base.item() == pytest.approx(0.3 * last, rel=1e-9)


def test_weight_decay_covers_the_weights_of_every_layer_but_not_biases():
    d = nonlinear_d()
    ref, pol = batches()
    base, _ = disc_loss(d, ref, pol, AmpConfig(grad_penalty=0.0, **NO_REG))
    dec, _ = disc_loss(d, ref, pol, AmpConfig(grad_penalty=0.0, logit_reg=0.0, weight_decay=0.02))
    linears = [m for m in d.net if isinstance(m, torch.nn.Linear)]
    assert len(linears) == 3
    weights = sum(float((m.weight.detach() ** 2).sum()) for m in linears)
    assert dec.item() - base.item() == pytest.approx(0.02 * weights, rel=1e-9)


def test_lsgan_targets_are_plus_one_for_reference_and_minus_one_for_policy():
    d = nonlinear_d()
    ref, pol = batches()
    loss, m = disc_loss(d, ref, pol, AmpConfig(grad_penalty=0.0, **NO_REG))
    with torch.no_grad():
        dr, dp = d(ref), d(pol)
    expect = ((dr - 1) ** 2).mean() + ((dp + 1) ** 2).mean()
    assert loss.item() == pytest.approx(expect.item(), rel=1e-9)
    assert m["disc_ref_accuracy"] == pytest.approx((dr > 0).double().mean().item())
    assert m["disc_policy_accuracy"] == pytest.approx((dp < 0).double().mean().item())


class Identity(Discriminator):
    """D(x) = x (1-D, identity normaliser): the style reward as a function of the logit."""

    def __init__(self):
        super().__init__(1, hidden=())
        with torch.no_grad():
            self.net[0].weight.fill_(1.0)
            self.net[0].bias.zero_()
        self.amp_norm.var.fill_(1.0 - self.amp_norm.eps)
        self.amp_norm.clip = 100.0


def test_bce_style_reward_is_minus_log_one_minus_sigmoid_not_its_mirror():
    d = Identity()
    logits = torch.tensor([[2.0], [-1.5]])
    r = style_reward(d, logits, AmpConfig(loss="bce", style_reward_scale=1.0)).numpy()
    expect = [-math.log(1 - 1 / (1 + math.exp(-2.0))), -math.log(1 - 1 / (1 + math.exp(1.5)))]
    mirror = [-math.log(1 / (1 + math.exp(-2.0))), -math.log(1 / (1 + math.exp(1.5)))]
    assert abs(expect[0] - mirror[0]) > 1.0
    np.testing.assert_allclose(r, expect, rtol=1e-5)
    assert style_reward(d, torch.tensor([[50.0]]), AmpConfig(loss="bce", style_reward_scale=1.0)).item() == pytest.approx(-math.log(1e-4))


def test_lsgan_style_reward_is_clipped_at_zero_and_scaled():
    d = Identity()
    r = style_reward(d, torch.tensor([[1.0], [0.0], [-1.0], [-3.0], [3.0]]), AmpConfig(style_reward_scale=2.0))
    np.testing.assert_allclose(r.numpy(), 2.0 * np.array([1.0, 0.75, 0.0, 0.0, 0.0]), atol=1e-6)
