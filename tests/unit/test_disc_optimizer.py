"""D's optimiser: the paper's SGD with momentum (Adam, measured worse, is retired: docs/changelog.md). Its first two
steps are −lr·g1 and −lr·(μ·g1 + g2), so a builder that silently built another optimiser is caught."""

import pytest
import torch

from amprl.algo.amp import disc_loss, update_discriminator
from amprl.builder import build_disc_optimizer
from amprl.config import Config
from amprl.nn.models import Discriminator


def setup():
    cfg = Config.load(overrides=["amp.learning_rate=0.01", "amp.momentum=0.5"])
    torch.manual_seed(0)
    d = Discriminator(4, hidden=(8,))
    g = torch.Generator().manual_seed(1)
    ref, pol = torch.randn(16, 4, generator=g) + 1, torch.randn(16, 4, generator=g) - 1
    loss, _ = disc_loss(d, ref, pol, cfg.amp)
    grads = [p.detach().clone() for p in torch.autograd.grad(loss, list(d.net.parameters()))]
    return cfg, d, ref, pol, grads


def test_the_first_two_d_steps_are_sgd_with_momentum():
    cfg, d, ref, pol, g1 = setup()
    opt = build_disc_optimizer(cfg, d)
    before = [p.detach().clone() for p in d.net.parameters()]
    update_discriminator(d, opt, [ref], [pol], cfg.amp)
    step1 = [p.detach() - b for p, b in zip(d.net.parameters(), before)]
    assert isinstance(opt, torch.optim.SGD) and opt.defaults["momentum"] == 0.5
    for s, g in zip(step1, g1):
        torch.testing.assert_close(s, -0.01 * g, rtol=1e-4, atol=1e-7)
    # second step: momentum buffer 0.5·g1 + g2
    loss, _ = disc_loss(d, ref, pol, cfg.amp)
    g2 = torch.autograd.grad(loss, list(d.net.parameters()))
    mid = [p.detach().clone() for p in d.net.parameters()]
    update_discriminator(d, opt, [ref], [pol], cfg.amp)
    for p, m, a, b in zip(d.net.parameters(), mid, g1, g2):
        torch.testing.assert_close(p.detach() - m, -0.01 * (0.5 * a + b), rtol=1e-4, atol=1e-7)


def test_the_retired_optimiser_key_is_refused_naming_it_and_where_it_went():
    from amprl.errors import AmprlError

    with pytest.raises(AmprlError, match="amp.optimizer .*changelog"):
        Config.load(overrides=["amp.optimizer=adam"])
