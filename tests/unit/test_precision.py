"""Mixed precision (``train.precision``): what runs in bf16, what stays fp32, and the tolerances that hold
against fp32 on the networks' real sizes (1024-512)."""

import math

import pytest
import torch

from amprl.algo.amp import disc_loss
from amprl.algo.ppo import add_proximal_log_probs, ppo_update
from amprl.checkpoint import load_checkpoint
from amprl.config import AmpConfig, Config, PPOConfig
from amprl.nn.models import Discriminator, GaussianPolicy, ValueNet
from amprl.nn.precision import describe_precision, resolve_precision, set_precision
from amprl.run_folder import CHECKPOINT
from amprl.train import new_run, resumed_run
from tests.unit.test_training_wiring import TINY


def test_auto_is_bf16_only_where_the_cpu_computes_it_natively(monkeypatch):
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: True)
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: False)
    assert resolve_precision("auto") == "bf16"
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)
    assert resolve_precision("auto") == "fp32"
    assert resolve_precision("bf16") == "bf16" and resolve_precision("fp32") == "fp32"  # asked for: as asked
    assert "emulated" in describe_precision("bf16") and "lacks native bf16" in describe_precision("auto")
    with pytest.raises(ValueError, match="auto, fp32 or bf16"):
        resolve_precision("fp16")


def real_size_nets(seed=0):
    torch.manual_seed(seed)
    policy = GaussianPolicy(223, 28, hidden=(1024, 512))
    value = ValueNet(223, hidden=(1024, 512), obs_norm=policy.obs_norm)
    disc = Discriminator(210, hidden=(1024, 512))
    with torch.no_grad():
        policy.mean_net[-1].weight.normal_(0, 0.05)  # a mean that depends on the input, as after training
        value.net[-1].weight.normal_(0, 0.5)  # V of tens, as returns at γ 0.99 are
    return policy, value, disc


def test_hidden_layers_run_in_bf16_and_every_output_is_fp32_within_stated_tolerance():
    policy, value, disc = real_size_nets()
    x, z = torch.randn(512, 223), torch.randn(512, 210)
    with torch.no_grad():
        ref = policy.mean(x), value(x), disc(z)
    set_precision((policy, value, disc), "bf16")
    dtypes = []
    hook = policy.mean_net[2].register_forward_hook(lambda m, i, o: dtypes.append(o.dtype))
    with torch.no_grad():
        got = policy.mean(x), value(x), disc(z)
    hook.remove()
    assert dtypes == [torch.bfloat16]  # a hidden layer's matmul ran in bf16 …
    for r, g in zip(ref, got):
        assert g.dtype == torch.float32  # … and the output layer in fp32
        err = (g - r).abs().max() / r.abs().max()
        assert 1e-5 < err < 2e-2, err  # bf16 really ran (not bit-equal), within 2 % of the output's range
    keys = {k: v.dtype for k, v in policy.state_dict().items()}
    set_precision((policy,), "fp32")
    assert keys == {k: v.dtype for k, v in policy.state_dict().items()}  # nothing saved changes
    assert torch.bfloat16 not in keys.values()


def test_disc_loss_gradient_penalty_and_gradients_under_bf16_match_fp32_within_tolerance():
    """Loss within 1 %, gradient penalty within 5 %, each weight's gradient at cosine > 0.99 of fp32's."""
    _, _, disc = real_size_nets()
    g = torch.Generator().manual_seed(1)
    ref, pol = torch.randn(256, 210, generator=g) + 0.5, torch.randn(256, 210, generator=g)
    disc.amp_norm.update(torch.cat([ref, pol]))
    cfg = AmpConfig()
    out = {}
    for p in ("fp32", "bf16"):
        set_precision((disc,), p)
        disc.zero_grad()
        loss, m = disc_loss(disc, ref, pol, cfg)
        loss.backward()
        out[p] = (m, [q.grad.clone() for q in disc.net.parameters()])
    (m32, g32), (m16, g16) = out["fp32"], out["bf16"]
    assert m16["disc_loss"] == pytest.approx(m32["disc_loss"], rel=1e-2)
    assert m16["disc_grad_penalty"] == pytest.approx(m32["disc_grad_penalty"], rel=5e-2)
    assert m16["disc_grad_penalty"] != m32["disc_grad_penalty"]  # the penalty's double backward ran in bf16
    for a, b in zip(g32, g16):
        assert torch.nn.functional.cosine_similarity(a.flatten(), b.flatten(), dim=0) > 0.99


def bandit(n=2048):
    torch.manual_seed(0)
    policy = GaussianPolicy(3, 1, hidden=(256, 256), log_std=math.log(0.3))
    value = ValueNet(3, hidden=(256, 256), obs_norm=policy.obs_norm)
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(n, 3, generator=g)
    policy.obs_norm.update(obs)
    with torch.no_grad():
        act, logp = policy.act(obs, g)  # behaviour log-probs of the fp32 policy (as an fp32 actor's)
        adv = (act - policy.mean(obs)).squeeze(-1)
    return policy, value, {"obs": obs, "actions": act, "log_probs": logp, "advantages": adv,
                           "returns": torch.full((n,), 3.0)}


def test_a_bf16_ppo_update_anchors_at_its_own_forward_pass_and_learns_as_fp32_does(monkeypatch):
    """The fresh anchor makes the first ratio exactly 1 under bf16 (the fp32 behaviour log-probs would be
    off by the rounding of μ); the update moves the mean towards positive advantages as fp32's does."""
    import amprl.algo.ppo as ppo

    cfg = PPOConfig(epochs=2, minibatch_size=256, policy_lr=3e-3, value_lr=2e-2, bound_loss_weight=0.0)
    moved = {}
    real = ppo.clipped_surrogate_loss
    for p in ("fp32", "bf16"):
        policy, value, batch = bandit()
        set_precision((policy, value), p)
        ratios = []
        monkeypatch.setattr(ppo, "clipped_surrogate_loss", lambda r, a, c: ratios.append(r.detach()) or real(r, a, c))
        lag = torch.zeros(len(batch["obs"]), dtype=torch.long)
        batch = add_proximal_log_probs(policy, batch, lag, anchor_fresh=p == "bf16")
        with torch.no_grad():
            before = policy.mean(batch["obs"]).mean().item()
        opt_p = torch.optim.Adam(policy.mean_net.parameters(), lr=cfg.policy_lr)
        opt_v = torch.optim.Adam(value.net.parameters(), lr=cfg.value_lr)
        m = ppo_update(policy, value, opt_p, opt_v, batch, cfg, torch.Generator().manual_seed(1))
        with torch.no_grad():
            moved[p] = policy.mean(batch["obs"]).mean().item() - before
        assert torch.equal(ratios[0], torch.ones_like(ratios[0])) or p == "fp32"
        assert m["value_loss"] < 9.0  # V moved towards its targets (3.0) from ~0
    assert moved["fp32"] > 0.02 and moved["bf16"] == pytest.approx(moved["fp32"], rel=0.1)


def tiny(*extra):
    return Config.load(overrides=[*TINY, "env.num_envs=8", "train.steps_per_iteration=16", *extra])


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_a_tiny_trainer_learns_in_either_precision(tmp_path, precision):
    """Over 12 iterations (D's step raised so that it moves that fast) D comes to tell every reference sample
    from the policy's and V's loss falls at least threefold; the PPO step's own learning is the bandit above."""
    cfg = tiny(f"train.precision={precision}", "ppo.hidden=[128,64]", "amp.hidden=[128,64]",
               "amp.updates_per_iteration=4", "amp.learning_rate=1e-3", "ppo.value_lr=2e-3",
               "ppo.epochs=2")  # (2 passes over each 128-sample rollout: V's loss falls within the 12 iterations)
    with new_run(cfg, tmp_path / precision) as tr:
        assert tr.agent.precision == precision
        rows = [tr.train_iteration() for _ in range(12)]
    first, last = rows[0], rows[-3:]
    assert first["disc_ref_accuracy"] < 0.5 and min(r["disc_ref_accuracy"] for r in last) > 0.9
    assert max(r["disc_loss"] for r in last) < 0.6 * first["disc_loss"]
    assert sum(r["value_loss"] for r in last) / 3 < first["value_loss"] / 3


def fp32_then_bf16(run, check=lambda tr, changes: None):
    """A tiny run trained one iteration in fp32, then resumed for one in bf16 (``check`` sees the resumed one)."""
    with new_run(tiny("train.precision=fp32"), run) as tr:
        tr.train_iteration()
        tr.save()
    with resumed_run(run, ["train.precision=bf16"]) as (tr, changes):
        check(tr, changes)
        tr.train_iteration()
        tr.save()


def test_a_run_resumes_under_another_precision_and_its_checkpoint_stays_fp32(tmp_path):
    def resumed_in_bf16(tr, changes):
        assert changes == {"train.precision": ("fp32", "bf16")} and tr.agent.precision == "bf16"
        assert tr.policy.bf16 and tr.value.bf16 and tr.disc.bf16

    run = tmp_path / "run"
    fp32_then_bf16(run, resumed_in_bf16)
    state = load_checkpoint(run / CHECKPOINT)
    floats = [v for part in ("policy", "value", "disc") for v in state[part].values() if v.is_floating_point()]
    assert floats and all(v.dtype in (torch.float32, torch.float64) for v in floats)
    assert all(v.dtype == torch.float32 for v in state["policy_opt"]["state"][0].values() if torch.is_tensor(v)
               and v.is_floating_point() and v.dim() > 0)


def test_bf16_log_probs_do_not_depend_on_the_batch_they_are_computed_in():
    """Why the embedded trainer's bf16 update may anchor at the rollout's own log-probs (``same_numerics``): the
    rollout's batches of 64 and the update's minibatches give bit-equal log-probs on one device."""
    policy, _, _ = real_size_nets()
    policy.obs_norm.update(torch.randn(1000, 223))
    set_precision((policy,), "bf16")
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(1024, 223, generator=g)
    acts, logps = zip(*(policy.act(obs[i : i + 64], g) for i in range(0, 1024, 64)))
    with torch.no_grad():
        again = torch.cat([policy.log_prob(obs[i : i + 512], torch.cat(acts)[i : i + 512]) for i in (0, 512)])
    assert torch.equal(again, torch.cat(logps))
