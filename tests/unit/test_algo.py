"""AMP and PPO pieces against hand-computed values."""

import math

import numpy as np
import pytest
import torch

from amprl.algo.amp import PolicyFeatureReplay, disc_loss, style_reward, update_discriminator
from amprl.algo.gae import compute_gae
from amprl.algo.ppo import action_bound_loss, clipped_surrogate_loss
from amprl.config import AmpConfig, Config, EnvConfig, TaskConfig
from amprl.nn.models import Discriminator, GaussianPolicy
from amprl.nn.normalizer import RunningNorm


class FixedD(Discriminator):
    """D(z) = w·z + b with a known gradient, for checking the loss terms."""

    def __init__(self, dim, w, b):
        super().__init__(dim, hidden=())
        with torch.no_grad():
            self.net[0].weight.copy_(torch.as_tensor(w, dtype=torch.float32)[None])
            self.net[0].bias.fill_(b)


def test_lsgan_loss_terms_and_gp_on_the_normalised_input():
    cfg = AmpConfig(grad_penalty=10.0, logit_reg=0.0, weight_decay=0.0)
    d = FixedD(2, [0.5, -1.0], 0.25)
    d.amp_norm.mean.copy_(torch.tensor([1.0, -1.0], dtype=torch.float64))
    d.amp_norm.var.copy_(torch.tensor([4.0, 0.25], dtype=torch.float64) - d.amp_norm.eps)  # std 2 and 0.5
    ref = torch.tensor([[3.0, -1.0]])  # z = (1, 0) → D = 0.75
    pol = torch.tensor([[1.0, -0.5]])  # z = (0, 1) → D = -0.75
    loss, m = disc_loss(d, ref, pol, cfg)
    # gradient w.r.t. z is w (not w / std, which a penalty on the raw input would give)
    expect = (0.75 - 1) ** 2 + (-0.75 + 1) ** 2 + 0.5 * 10.0 * (0.5**2 + 1.0**2)
    assert loss.item() == pytest.approx(expect, rel=1e-5)
    assert m["disc_grad_penalty"] == pytest.approx(1.25, rel=1e-5)
    assert m["disc_ref_mean"] == pytest.approx(0.75) and m["disc_policy_mean"] == pytest.approx(-0.75)
    assert m["disc_ref_accuracy"] == 1.0 and m["disc_policy_accuracy"] == 1.0


def test_logit_regularisation_and_weight_decay_terms():
    d = FixedD(2, [0.5, -1.0], 0.0)
    base, _ = disc_loss(d, torch.zeros(1, 2), torch.zeros(1, 2), AmpConfig(grad_penalty=0, logit_reg=0, weight_decay=0))
    reg, _ = disc_loss(d, torch.zeros(1, 2), torch.zeros(1, 2), AmpConfig(grad_penalty=0, logit_reg=0.1, weight_decay=0.01))
    assert reg.item() - base.item() == pytest.approx((0.1 + 0.01) * 1.25, rel=1e-5)


def test_bce_variant_same_interface():
    d = FixedD(1, [1.0], 0.0)
    loss, m = disc_loss(d, torch.tensor([[2.0]]), torch.tensor([[-1.0]]), AmpConfig(loss="bce", grad_penalty=0, logit_reg=0, weight_decay=0))
    assert loss.item() == pytest.approx(math.log(1 + math.exp(-2.0)) + math.log(1 + math.exp(-1.0)), rel=1e-5)
    r = style_reward(d, torch.tensor([[0.0]]), AmpConfig(loss="bce", style_reward_scale=1.0))
    assert r.item() == pytest.approx(math.log(2.0), rel=1e-5)


def test_style_reward_eq7():
    d = FixedD(1, [1.0], 0.0)
    r = style_reward(d, torch.tensor([[1.0], [0.0], [-1.0], [-3.0]]), AmpConfig(style_reward_scale=2.0))
    np.testing.assert_allclose(r.numpy(), 2.0 * np.array([1.0, 0.75, 0.0, 0.0]), atol=1e-4)  # normaliser eps


def test_normaliser_is_exact_and_includes_the_batch_it_normalises():
    rng = np.random.default_rng(0)
    chunks = [rng.normal(3.0, 2.0, size=(n, 4)) for n in (7, 100, 1)]
    norm = RunningNorm(4, clip=100.0)
    for c in chunks:
        norm.update(c)
    allx = np.concatenate(chunks)
    np.testing.assert_allclose(norm.mean.numpy(), allx.mean(0), rtol=1e-12)
    np.testing.assert_allclose(norm.var.numpy(), allx.var(0), rtol=1e-10)
    fresh = RunningNorm(4, clip=100.0)
    batch = torch.from_numpy(rng.normal(10.0, 3.0, size=(512, 4)))
    fresh.update(batch)  # update first …
    z = fresh(batch)  # … then normalise: the batch is standardised by its own statistics
    assert z.mean().abs().item() < 1e-6 and abs(z.std().item() - 1) < 1e-2


def test_trainer_updates_the_amp_normaliser_before_the_discriminator_loss(monkeypatch, tmp_path):
    import amprl.algo.amp as amp
    from amprl.train import Trainer

    cfg = Config.load(overrides=["env.num_envs=4", "train.steps_per_iteration=8", "ppo.hidden=[32]", "amp.hidden=[32]",
                                 "amp.replay_size=1000", "amp.updates_per_iteration=1"])
    tr = Trainer(cfg, tmp_path)
    seen = {}
    real = amp.disc_loss

    def spy(disc, ref, pol, c):
        seen["count"] = disc.amp_norm.count.item()
        seen["n"] = len(ref) + len(pol)
        return real(disc, ref, pol, c)

    monkeypatch.setattr(amp, "disc_loss", spy)
    tr.update_disc(tr.collect())
    assert seen["count"] == seen["n"]  # this batch was already in the statistics when D saw it


def test_gae_termination_and_truncation():
    gamma, lam = 0.9, 0.5
    r = torch.tensor([[1.0], [1.0], [1.0]])
    v = torch.tensor([[0.5], [0.5], [0.5]])
    nv = torch.tensor([[0.5], [2.0], [0.5]])  # V(s_{t+1}) pre-reset; step 1 ends the episode
    f = torch.zeros(3, 1, dtype=torch.bool)
    t1 = f.clone()
    t1[1] = True
    # termination at step 1: no bootstrap there, and no advantage flows back across it
    adv, ret = compute_gae(r, v, nv, terminated=t1, truncated=f, gamma=gamma, lam=lam)
    d2 = 1 + 0.9 * 0.5 - 0.5
    d1 = 1 - 0.5
    d0 = 1 + 0.9 * 0.5 - 0.5
    np.testing.assert_allclose(adv[:, 0].numpy(), [d0 + gamma * lam * d1, d1, d2], rtol=1e-6)
    # truncation at step 1: bootstrap from V(s_T) = 2.0, still no flow across the boundary
    adv, ret = compute_gae(r, v, nv, terminated=f, truncated=t1, gamma=gamma, lam=lam)
    d1 = 1 + 0.9 * 2.0 - 0.5
    np.testing.assert_allclose(adv[:, 0].numpy(), [d0 + gamma * lam * d1, d1, d2], rtol=1e-6)
    np.testing.assert_allclose(ret.numpy(), (adv + v).numpy())


def test_clipped_surrogate_and_bound_loss():
    ratio = torch.tensor([1.5, 0.5, 1.1])
    adv = torch.tensor([1.0, 1.0, -2.0])
    # min(1.5, 1.2)=1.2 ; min(0.5, 0.8)=0.5 ; min(-2.2, -2.2)=-2.2
    assert clipped_surrogate_loss(ratio, adv, 0.2).item() == pytest.approx(-(1.2 + 0.5 - 2.2) / 3)
    mu = torch.tensor([[1.5, -0.2], [-3.0, 0.0]])
    assert action_bound_loss(mu).item() == pytest.approx((0.25 + 4.0) / 2)


def test_replay_keeps_everything_until_full_then_replaces_with_keep_prob():
    rng = np.random.default_rng(0)
    buf = PolicyFeatureReplay(100, 1, keep_prob=0.1)
    buf.insert(torch.arange(60, dtype=torch.float32)[:, None], rng)
    assert buf.size == 60 and set(buf.data[:60, 0].tolist()) == set(range(60))
    buf.insert(torch.arange(60, 100, dtype=torch.float32)[:, None], rng)
    assert buf.size == 100
    buf.insert(torch.full((10000, 1), -1.0), rng)
    replaced = (buf.data[:, 0] == -1).float().mean().item()
    assert replaced > 0.99  # ≈ 1 000 replacements over 100 slots: 1 − 0.99^1000 of them hit
    small = PolicyFeatureReplay(100, 1, keep_prob=0.01)
    small.insert(torch.zeros(100, 1), rng)
    small.insert(torch.ones(1000, 1), rng)
    assert 0.0 < small.data.mean().item() < 0.2  # ≈ 1 − exp(−0.1) of the slots
    assert small.sample(64, rng).shape == (64, 1)


def test_replay_draws_the_current_batch_fraction_from_the_newest_inserts():
    rng = np.random.default_rng(0)
    buf = PolicyFeatureReplay(1000, 1, keep_prob=1e-12, recent_capacity=50)  # the buffer keeps only 0s
    buf.insert(torch.zeros(1000, 1), rng)  # full of old samples (0)
    buf.insert(torch.ones(30, 1), rng)  # two batches that wrap the ring: 30 + 40 > 50
    buf.insert(torch.full((40, 1), 2.0), rng)
    assert buf.newest(50)[:, 0].tolist() == [1.0] * 10 + [2.0] * 40  # the last 50, oldest first
    x = buf.sample(4000, rng, recent_fraction=0.5)[:, 0]
    assert (x > 0).sum().item() == 2000  # exactly half from the ring
    assert (x[:2000] > 0).float().mean().item() == pytest.approx(0.5, abs=0.05)  # shuffled, not stacked
    assert abs((x == 2).sum().item() - 1600) < 100  # uniform over the ring: 40 of its 50 are 2s
    assert (buf.sample(4000, rng)[:, 0] == 0).all()  # fraction 0: the buffer alone, as before
    restored = PolicyFeatureReplay(1000, 1, keep_prob=0.01, recent_capacity=50)
    restored.load_state_dict(buf.state_dict())
    assert torch.equal(restored.newest(50), buf.newest(50)) and torch.equal(restored.data, buf.data)
    a, b = np.random.default_rng(7), np.random.default_rng(7)  # exact resume: the same draws give the same rows
    assert torch.equal(restored.sample(500, a, 0.5), buf.sample(500, b, 0.5))
    smaller = PolicyFeatureReplay(1000, 1, keep_prob=0.01, recent_capacity=20)  # resumed with a smaller batch
    smaller.load_state_dict(buf.state_dict())
    assert smaller.newest(20)[:, 0].tolist() == [2.0] * 20
    old_ckpt = {k: buf.state_dict()[k] for k in ("data", "size")}  # written before the ring existed
    restored.load_state_dict(old_ckpt)
    a, b = np.random.default_rng(3), np.random.default_rng(3)  # an empty ring: every draw is from the buffer
    assert restored.recent_size == 0 and torch.equal(restored.sample(100, a, 0.5), restored.sample(100, b, 0.0))


def test_unseen_policy_accuracy_is_the_share_of_scored_transitions_with_negative_output():
    from amprl.algo.amp import score_transitions

    d = FixedD(1, [1.0], 0.0)  # D(z) = z, identity normaliser
    amp_obs = torch.tensor([[-2.0], [-0.5], [0.5], [-3.0]]).reshape(2, 2, 1)
    cfg = AmpConfig()
    r_s, total, acc = score_transitions(d, amp_obs, torch.zeros(2, 2), 0.0, cfg)
    assert acc == 0.75
    assert r_s.shape == (2, 2) and torch.allclose(total, r_s)
    assert r_s[1, 0].item() == pytest.approx(cfg.style_reward_scale * (1 - 0.25 * 0.5**2))


def test_discriminator_separates_reference_from_random_policy(character):
    from amprl.env.env import CharacterEnv
    from amprl.motion.library import MotionLibrary
    from amprl.motion.synth import synth_walk

    lib = MotionLibrary([synth_walk(character=character)], character=character)
    env = CharacterEnv(EnvConfig(num_envs=32), TaskConfig(), lib, seed=0)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pol = []
    for _ in range(40):
        *_, info = env.step(rng.uniform(-1, 1, (32, env.action_dim)))
        pol.append(info["amp_obs"])
    pol = torch.from_numpy(np.concatenate(pol))
    torch.manual_seed(0)
    d = Discriminator(env.amp_obs_dim)
    opt = torch.optim.Adam(d.net.parameters(), lr=1e-4)
    cfg = AmpConfig()
    for _ in range(5):  # 5 × 20 = 100 updates
        ref = torch.from_numpy(lib.sample_amp_obs(20 * 256, 2, env.dt, rng))
        pb = pol[torch.from_numpy(rng.integers(0, len(pol), 20 * 256))]
        d.amp_norm.update(torch.cat([ref, pb]))
        m = update_discriminator(d, opt, ref.split(256), pb.split(256), cfg)
    ref = torch.from_numpy(lib.sample_amp_obs(2000, 2, env.dt, rng))
    with torch.no_grad():
        acc = 0.5 * ((d(ref) > 0).float().mean() + (d(pol) < 0).float().mean()).item()
    assert acc > 0.95, m  # (0.995 after these 100 updates; 300 took three times as long for the same answer)


def test_policy_log_std_fixed_by_default_and_learnable_on_request():
    p = GaussianPolicy(5, 3)
    assert not p.log_std.requires_grad and torch.allclose(p.log_std, torch.full((3,), -2.9))
    assert GaussianPolicy(5, 3, learn_std=True).log_std.requires_grad
