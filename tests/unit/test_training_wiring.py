"""The wiring between rollout, reward mixing, GAE and PPO in the embedded trainer, on a real env."""

import numpy as np
import pytest
import torch

from amprl.algo.amp import mix_rewards
from amprl.algo.rollout import Rollout, collect_rollout
from amprl.config import Config
from amprl.builder import build_env, build_models, model_dims
from amprl.train import Trainer

# The serial reference (each rollout trained by the policy that collected it): overlap off, whatever the cores;
# the overlapped trainer has its own tests (test_overlap.py).
TINY = ["env.num_envs=4", "train.steps_per_iteration=8", "ppo.hidden=[32]", "amp.hidden=[32]", "amp.replay_size=1000",
        "amp.updates_per_iteration=1", "amp.batch_size=16", "train.overlap=false"]


def tiny_trainer(tmp_path, *extra) -> Trainer:
    tr = Trainer(Config.load(overrides=TINY + list(extra)), tmp_path)
    with torch.no_grad():  # a policy whose mean really depends on the (normalised) observation
        tr.policy.mean_net[-1].weight.normal_(0.0, 0.3)
    return tr


def test_first_minibatch_ratio_is_one_with_the_normaliser_the_rollout_used(tmp_path, monkeypatch):
    """Behaviour log-probs from the rollout equal the update's before any step: the rollout and the
    update use the same log-prob and the same observation normaliser (updated only after PPO)."""
    import amprl.algo.ppo as ppo

    tr = tiny_trainer(tmp_path, "ppo.minibatch_size=8")
    ratios = []
    real = ppo.clipped_surrogate_loss
    monkeypatch.setattr(ppo, "clipped_surrogate_loss", lambda r, a, c: ratios.append(r.detach().clone()) or real(r, a, c))
    for _ in range(2):  # the second iteration runs with a normaliser that the first update changed
        n = len(ratios)
        tr.train_iteration()
        torch.testing.assert_close(ratios[n], torch.ones_like(ratios[n]), atol=1e-3, rtol=0)


def test_observation_normaliser_counts_each_rollout_once_after_the_update(tmp_path):
    tr = tiny_trainer(tmp_path)
    n0 = tr.policy.obs_norm.count.item()
    assert n0 == 0  # nothing before the first rollout (as in the cluster, whose learner sees no env)
    tr.train_iteration()
    assert tr.policy.obs_norm.count.item() == n0 + 4 * 8
    assert tr.value.obs_norm is tr.policy.obs_norm  # one normaliser for policy and value


def test_reward_mix_weights_task_by_w_g_and_style_by_one_minus_w_g():
    r_g, r_s = torch.tensor([1.0, 0.0]), torch.tensor([0.0, 1.0])
    torch.testing.assert_close(mix_rewards(r_g, r_s, 0.3), torch.tensor([0.3, 0.7]))


def test_style_task_trains_on_the_style_reward_alone(tmp_path):
    tr = tiny_trainer(tmp_path)
    assert tr.task_weight == 0.0
    rollout = tr.collect()
    r_s, total, _ = tr.score(rollout)
    assert r_s.abs().sum() > 0
    torch.testing.assert_close(total, r_s)  # swapped weights would give the (zero) task reward


def test_task_reward_weight_from_the_config_mixes_task_and_style(tmp_path):
    tr = tiny_trainer(tmp_path, "task.name=heading", "amp.task_reward_weight=0.3")
    rollout = tr.collect()
    r_s, total, _ = tr.score(rollout)
    assert rollout.task_rewards.abs().sum() > 0
    torch.testing.assert_close(total, 0.3 * rollout.task_rewards + 0.7 * r_s)
    assert tiny_trainer(tmp_path, "task.name=heading").task_weight == 0.5  # the task's own default


def test_truncated_steps_keep_the_pre_reset_observation_as_next_obs():
    """With a 3-step time limit, ``next_obs`` at the truncated step is the observation a run without
    the limit sees at step 3 (same seed, deterministic policy), not the reset observation."""
    cfg = Config.load(overrides=TINY + ["env.episode_steps=3"])
    long_cfg = Config.load(overrides=TINY)
    short, long_ = build_env(cfg), build_env(long_cfg)
    policy, _, _ = build_models(cfg, model_dims(cfg, short.character), short.motion_lib)
    g = torch.Generator().manual_seed(0)
    obs_s, _ = short.reset(seed=5)
    obs_l, _ = long_.reset(seed=5)
    rs, _ = collect_rollout(short, policy, obs_s, 5, g, (0, 0), deterministic=True)
    rl, _ = collect_rollout(long_, policy, obs_l, 5, g, (0, 0), deterministic=True)
    assert rs.truncated[2].all() and not rs.truncated[[0, 1, 3, 4]].any() and not rl.truncated.any()
    torch.testing.assert_close(rs.next_obs[2], rl.obs[3])  # pre-reset
    assert not torch.allclose(rs.next_obs[2], rs.obs[3])  # the reset observation is something else
    torch.testing.assert_close(rs.next_obs[:2], rs.obs[1:3])  # elsewhere next_obs is the next obs


def _hand_rollout(obs_dim, terminated, truncated, rewards):
    T, N = rewards.shape
    g = torch.Generator().manual_seed(0)
    return Rollout(obs=torch.randn(T, N, obs_dim, generator=g), actions=torch.zeros(T, N, 28),
                   log_probs=torch.zeros(T, N), task_rewards=rewards, amp_obs=torch.zeros(T, N, 210),
                   next_obs=torch.randn(T, N, obs_dim, generator=g) * 3.0, terminated=terminated,
                   truncated=truncated, policy_version=(0, 0))


def test_ppo_batch_bootstraps_truncated_steps_from_next_obs_and_not_terminated_ones(tmp_path):
    tr = tiny_trainer(tmp_path)
    gamma = tr.cfg.ppo.gamma
    f = torch.zeros(2, 2, dtype=torch.bool)
    term, trunc = f.clone(), f.clone()
    term[1, 0] = True  # env 0 ends by termination at the last step …
    trunc[1, 1] = True  # … env 1 by the time limit
    r = torch.tensor([[0.5, 0.25], [1.0, 2.0]])
    ro = _hand_rollout(tr.env.obs_dim, term, trunc, r)
    batch, values = tr.ppo_batch(ro, r)
    ret = batch["returns"].reshape(2, 2)
    with torch.no_grad():
        v_next = tr.value(ro.next_obs[1, 1])
    assert ret[1, 0].item() == pytest.approx(1.0, abs=1e-6)  # no bootstrap after a termination
    assert ret[1, 1].item() == pytest.approx(2.0 + gamma * v_next.item(), rel=1e-5)
    torch.testing.assert_close(batch["returns"], batch["advantages"] + values.reshape(-1))


def test_rollout_log_probs_are_those_of_the_sampled_actions(tmp_path):
    tr = tiny_trainer(tmp_path)
    ro = tr.collect()
    T, N = ro.log_probs.shape
    with torch.no_grad():  # an independent reference: torch's own Normal
        mu = tr.policy.mean(ro.obs.reshape(T * N, -1))
        dist = torch.distributions.Normal(mu, tr.policy.log_std.exp().expand_as(mu))
        expect = dist.log_prob(ro.actions.reshape(T * N, -1)).sum(-1).reshape(T, N)
        at_mean = dist.log_prob(mu).sum(-1).reshape(T, N)
    torch.testing.assert_close(ro.log_probs, expect, atol=0, rtol=2e-5)
    assert (ro.log_probs - at_mean).abs().max() > 0.5  # sampled actions, not the mean
    assert np.all(np.isfinite(ro.actions.numpy()))


def test_current_batch_fraction_one_trains_d_on_this_iterations_rollout_only(tmp_path, monkeypatch):
    """With amp.current_batch_fraction=1 every policy sample of a D round is a transition of the rollout
    just collected (the buffer holds older ones too from the second iteration on); the row reports the
    scoring D's accuracy on that rollout."""
    import amprl.algo.agent as agent

    tr = tiny_trainer(tmp_path, "amp.current_batch_fraction=1.0")
    seen = []
    real = agent.discriminator_round
    monkeypatch.setattr(agent, "discriminator_round", lambda d, o, ref, pol, a: seen.append(pol.clone()) or real(d, o, ref, pol, a))
    rollouts = []
    real_collect = tr.collect
    monkeypatch.setattr(tr, "collect", lambda: rollouts.append(real_collect()) or rollouts[-1])
    import copy

    for _ in range(2):
        scoring_d = copy.deepcopy(tr.disc)  # the D that scores this iteration's rollout: before its own round
        m = tr.train_iteration()
        feats = rollouts[-1].amp_obs.reshape(-1, rollouts[-1].amp_obs.shape[-1])
        with torch.no_grad():
            expected = (scoring_d(feats) < 0).float().mean().item()
        assert m["unseen_policy_accuracy"] == pytest.approx(expected, abs=1e-9)
    assert tr.replay.size == 2 * 4 * 8
    for pol, rollout in zip(seen, rollouts):
        feats = rollout.amp_obs.reshape(-1, rollout.amp_obs.shape[-1])
        assert all((feats == row).all(-1).any() for row in pol)
    older = rollouts[0].amp_obs.reshape(-1, rollouts[0].amp_obs.shape[-1])
    assert not any((older == row).all(-1).any() for row in seen[1])


def test_a_behaviour_copy_of_the_policy_synced_after_each_update_trains_exactly_like_the_policy_itself(tmp_path):
    """`amprl train --device cuda` runs the env with a host copy of the policy, refreshed after every
    update (and on resume). Forced here on the CPU, it must reproduce the shared-policy run exactly."""
    import copy

    a = tiny_trainer(tmp_path / "a")
    b = tiny_trainer(tmp_path / "b")
    b.behaviour = copy.deepcopy(b.policy)
    for _ in range(3):
        ma, mb = a.train_iteration(), b.train_iteration()
        for k in ("style_reward", "policy_loss", "value_loss", "approx_kl", "episode_length"):
            assert ma[k] == mb[k] or (ma[k] != ma[k] and mb[k] != mb[k]), k
    for x, y in zip(b.behaviour.parameters(), b.policy.parameters()):
        assert torch.equal(x, y)


def test_train_refuses_a_device_it_cannot_use(tmp_path):
    from typer.testing import CliRunner

    from amprl.cli.main import app

    r = CliRunner().invoke(app, ["train", "--out", str(tmp_path / "r"), "--device", "tpu"])
    assert r.exit_code != 0 and "--device must be cpu or cuda" in (r.output + str(r.exception))


def test_a_generator_state_from_another_device_continues_from_a_derived_seed_with_a_warning(caplog):
    """A run moved between CPU and GPU: a CUDA generator's 16-byte state cannot be set on a CPU generator."""
    import logging

    import torch

    from amprl.train import restore_generator

    draws = []
    for _ in range(2):
        g = torch.Generator()
        with caplog.at_level(logging.WARNING, logger="amprl"):
            restore_generator(g, torch.arange(16, dtype=torch.uint8), "action-noise")
        draws.append(torch.rand(3, generator=g))
    assert torch.equal(draws[0], draws[1])  # the same saved state gives the same new stream
    assert "action-noise stream was drawn on another device" in caplog.text
    same = torch.Generator().manual_seed(5)
    g = torch.Generator()
    restore_generator(g, same.get_state(), "action-noise")  # a state of the same device is set as it was
    assert torch.equal(torch.rand(3, generator=g), torch.rand(3, generator=same))
