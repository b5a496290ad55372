"""Env semantics the learner relies on: the termination grace period, pre-reset final observations,
and the order of the states in an AMP observation (the same in the env and the motion library)."""

import numpy as np
import pytest

from amprl import rotations as rot
from amprl.config import EnvConfig, TaskConfig
from amprl.env.env import CharacterEnv
from amprl.features import amp_features
from amprl.motion.library import MotionLibrary
from amprl.motion.synth import synth_walk


@pytest.fixture(scope="module")
def walk_lib(character):
    return MotionLibrary([synth_walk(character=character)], character=character)


def hold_neutral(env):
    a = (np.clip(0.0, env.character.dof_low, env.character.dof_high) - env.action_mid) / env.action_half
    return np.tile(a, (env.num_envs, 1))


@pytest.mark.parametrize("grace", [0, 3, 5])
def test_character_lying_on_the_floor_is_terminated_exactly_after_the_grace_period(walk_lib, character, grace):
    env = CharacterEnv(EnvConfig(num_envs=3, default_pose_prob=1.0, early_termination=True,
                                 termination_grace_steps=grace), TaskConfig(), walk_lib, seed=0)
    env.reset(seed=0)
    qpos = character.neutral_qpos()
    qpos[2] = 0.15
    qpos[3:7] = rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2)
    low = np.delete(character.geoms_lowest_z(qpos[None])[0], character.contact_body_ids - 1)
    qpos[2] -= low.min() + 0.002  # lying on the floor: the lowest non-foot body 2 mm into it
    for i in range(env.num_envs):
        env.set_state(i, qpos, np.zeros(character.nv))
    for step in range(1, grace + 2):
        _, _, term, trunc, _ = env.step(hold_neutral(env))
        assert not trunc.any()
        if step <= grace:
            assert env.fallen.all(), f"not touching the floor at step {step}: the case does not test the grace"
            assert not term.any(), f"terminated at step {step}, inside the grace period of {grace}"
    assert term.all(), f"not terminated at step {grace + 1}, right after the grace period"


def test_final_obs_is_the_last_observation_before_the_reset(walk_lib):
    """An auto-resetting env's ``final_obs`` equals what the same env without auto-reset returns at
    the time limit; the observation it returns is the reset one. The AMP transition of that step
    also ends in the pre-reset state."""
    cfg = EnvConfig(num_envs=4, episode_steps=2)
    auto = CharacterEnv(cfg, TaskConfig(), walk_lib, seed=3)
    manual = CharacterEnv(cfg, TaskConfig(), walk_lib, seed=3, auto_reset=False)
    auto.reset(seed=3)
    manual.reset(seed=3)
    a = hold_neutral(auto)
    for _ in range(2):
        obs_a, _, _, trunc_a, info_a = auto.step(a)
        obs_m, _, _, trunc_m, info_m = manual.step(a)
    assert trunc_a.all() and trunc_m.all()
    np.testing.assert_array_equal(info_a["final_obs"], obs_m)
    assert np.abs(obs_a - info_a["final_obs"]).max() > 1e-3  # the returned obs is after the reset
    np.testing.assert_array_equal(info_a["amp_obs"], info_m["amp_obs"])


def test_amp_obs_after_a_step_is_phi_before_then_phi_after(walk_lib):
    env = CharacterEnv(EnvConfig(num_envs=4), TaskConfig(), walk_lib, seed=1)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    env.step(rng.uniform(-0.3, 0.3, (4, env.action_dim)))
    before = env.amp_features()
    _, _, term, trunc, info = env.step(rng.uniform(-0.3, 0.3, (4, env.action_dim)))
    after = env.amp_features()
    assert not (term | trunc).any()
    D = env.amp_dim
    assert np.abs(before - after).max() > 1e-3
    np.testing.assert_allclose(info["amp_obs"][:, :D], before, atol=1e-6)
    np.testing.assert_allclose(info["amp_obs"][:, D:], after, atol=1e-6)


def test_motion_library_amp_obs_is_phi_at_t_then_phi_at_t_plus_dt(walk_lib):
    ids = np.zeros(5, dtype=np.int64)
    t = np.linspace(0.1, 0.6, 5)
    dt = 1 / 30
    ref = walk_lib.amp_obs(ids, t, 2, dt)
    D = walk_lib.amp_feature_dim
    np.testing.assert_allclose(ref[:, :D], amp_features(walk_lib.character, walk_lib.state(ids, t)), atol=1e-6)
    np.testing.assert_allclose(ref[:, D:], amp_features(walk_lib.character, walk_lib.state(ids, t + dt)), atol=1e-6)
