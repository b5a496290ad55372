"""The shipped recipes (`--config deepmimic`): the authors' single-clip AMP configuration in amprl's units.

Our D loss at that configuration is exactly 4x the authors' (xbpeng/DeepMimic `learning/amp_agent.py`, written
out independently below from the same logits and weights), so our SGD step of 2.5e-6 is their 1e-5; the time
limit follows their pow-4 annealer; the D steps per iteration are derived as theirs."""

import math

import numpy as np
import pytest
import torch

from amprl.algo.amp import disc_loss
from amprl.config import Config
from amprl.env.curriculum import time_limit
from amprl.errors import ConfigError
from amprl.nn.models import Discriminator


def authors_disc_loss(disc: Discriminator, ref: torch.Tensor, pol: torch.Tensor) -> torch.Tensor:
    """ct_agent_humanoid_amp.txt: DiscGradPenalty 10, DiscLogitRegWeight 0.05, DiscWeightDecay 5e-4; each LSGAN
    term 0.5 * sum over the output of (d -+ 1)^2, batch means, then 0.5 * (expert + agent); tf.nn.l2_loss = sum/2
    over the weights (no biases); the penalty 0.5 * E |dD/dz|^2 on the expert inputs (normalised, as ours)."""
    z_ref = disc.amp_norm(ref).detach().requires_grad_(True)
    d_ref, d_pol = disc.forward_normalized(z_ref), disc.forward_normalized(disc.amp_norm(pol).detach())
    expert, agent = (0.5 * (d_ref - 1) ** 2).mean(), (0.5 * (d_pol + 1) ** 2).mean()
    grad = torch.autograd.grad(d_ref.sum(), z_ref, create_graph=True)[0]
    l2 = lambda w: 0.5 * (w**2).sum()  # noqa: E731
    weights = [m.weight for m in disc.net if isinstance(m, torch.nn.Linear)]
    return (0.5 * (expert + agent) + 10 * 0.5 * (grad**2).sum(-1).mean() + 0.05 * l2(disc.logit_layer.weight)
            + 5e-4 * sum(l2(w) for w in weights))


def test_the_deepmimic_recipe_resolves_by_name_and_states_the_authors_values():
    cfg = Config.load("deepmimic")
    a, p, e = cfg.amp, cfg.ppo, cfg.env
    assert (e.episode_steps_start, e.episode_steps, e.episode_anneal_samples, e.episode_anneal_power) == (
        15, 600, 32_000_000, 4.0)
    assert (a.learning_rate, a.grad_penalty, a.logit_reg, a.weight_decay) == (2.5e-6, 40.0, 0.1, 1e-3)
    assert (a.momentum, a.batch_size, a.style_reward_scale) == (0.9, 256, 2.0)
    assert a.updates_per_iteration == 32  # ceil(DiscStepsPerBatch 2 x 4,096 / 256)
    assert (p.gamma, p.lam, p.epochs, p.minibatch_size) == (0.95, 0.95, 1, 256)
    assert e.world_root and not Config.load(overrides=["task.name=heading"]).env.world_root  # (as their task runs)
    assert Config.load("deepmimic", ["env.num_envs=16"]).amp.updates_per_iteration == 8  # derived from the batch
    with pytest.raises(ConfigError, match="not a shipped recipe \\(deepmimic"):
        Config.load("deepmimc")


def test_the_defaults_are_the_recipe_without_its_time_limit_curriculum():
    """Chosen on walk and spinkick over 3 seeds (docs/results.md): every key the recipe sets is the default's,
    except the curriculum and its 20-s end, which the defaults replace by 10-s episodes from the start."""
    from amprl.config_resume import flatten

    recipe = flatten(Config.load("deepmimic").model_dump(mode="json"))
    defaults = flatten(Config.load().model_dump(mode="json"))
    differ = {k for k in recipe if recipe[k] != defaults[k]}
    assert differ == {"env.episode_steps", "env.episode_steps_start", "env.episode_anneal_samples",
                      "env.episode_anneal_power"}
    assert (defaults["env.episode_steps"], defaults["env.episode_steps_start"]) == (300, None)


def test_the_time_limit_follows_the_authors_pow4_annealer():
    """0.5 s + 19.5 s x (samples / 32M)^4: 0.69 s at 10M, 1.7 s at 16M, 20 s at 32M (at 30 Hz)."""
    env = Config.load("deepmimic").env
    expect = {0: 0.5, 10_000_000: 0.686, 16_000_000: 1.719, 32_000_000: 20.0, 50_000_000: 20.0}
    for samples, seconds in expect.items():
        assert time_limit(env, samples) == round(seconds * 30), samples
    linear = Config.load(overrides=["env.episode_steps_start=15", "env.episode_steps=600",
                                    "env.episode_anneal_samples=32000000"]).env
    assert time_limit(linear, 16_000_000) == round(15 + 585 / 2)  # power 1: the linear schedule as before


@pytest.mark.parametrize("seed", [0, 1])
def test_our_loss_at_the_recipe_is_four_times_the_authors_and_so_are_its_gradients(seed):
    torch.manual_seed(seed)
    disc = Discriminator(12, hidden=(32, 16)).double()
    with torch.no_grad():
        for w in disc.net.parameters():
            w.normal_(0, 0.5)
    g = torch.Generator().manual_seed(seed)
    ref, pol = torch.randn(64, 12, generator=g, dtype=torch.float64) + 0.3, torch.randn(64, 12, generator=g,
                                                                                        dtype=torch.float64)
    disc.amp_norm.update(torch.cat([ref, pol]))
    ours, _ = disc_loss(disc, ref, pol, Config.load("deepmimic").amp)
    theirs = authors_disc_loss(disc, ref, pol)
    assert ours.item() == pytest.approx(4 * theirs.item(), rel=1e-12)
    g_ours = torch.autograd.grad(ours, list(disc.net.parameters()))
    g_theirs = torch.autograd.grad(authors_disc_loss(disc, ref, pol), list(disc.net.parameters()))
    for a, b in zip(g_ours, g_theirs):
        torch.testing.assert_close(a, 4 * b, rtol=1e-10, atol=1e-14)
    # so SGD-momentum at 2.5e-6 on ours takes the authors' steps at 1e-5 (DiscStepSize) on theirs
    lr_ours, lr_theirs = Config.load("deepmimic").amp.learning_rate, 1e-5
    assert math.isclose(lr_ours * 4, lr_theirs)
    step = [lr_ours * a for a in g_ours]
    np.testing.assert_allclose(torch.cat([s.flatten() for s in step]).numpy(),
                               torch.cat([lr_theirs * b.flatten() for b in g_theirs]).numpy(), rtol=1e-10, atol=1e-18)


def test_d_steps_are_derived_unless_given_and_derived_again_when_a_resume_changes_their_inputs(tmp_path):
    assert Config.load().amp.updates_per_iteration == 32  # ceil(2 x 64 x 64 / 256)
    assert Config.load(overrides=["amp.updates_per_iteration=3"]).amp.updates_per_iteration == 3  # given: kept
    assert Config.load(overrides=["amp.steps_per_batch=1"]).amp.updates_per_iteration == 16
    with pytest.raises(ConfigError, match="steps_per_batch are both unset"):
        Config.load(overrides=["amp.steps_per_batch=null"])
    saved = tmp_path / "config.yaml"
    saved.write_text(Config.load().to_yaml())  # (a run folder's dump states the derived 32)
    assert Config.load_run(saved).amp.updates_per_iteration == 32
    assert Config.load_run(saved, ["amp.steps_per_batch=1"]).amp.updates_per_iteration == 16
    assert Config.load_run(saved, ["train.steps_per_iteration=32"]).amp.updates_per_iteration == 16
    assert Config.load_run(saved, ["amp.steps_per_batch=1", "amp.updates_per_iteration=5"]).amp.updates_per_iteration == 5
    assert Config.load_run(saved, ["ppo.epochs=2"]).amp.updates_per_iteration == 32
