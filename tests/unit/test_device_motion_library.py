"""The motion library on a torch device (env.warp_loop=device, issue 20) against its host twin, on the CPU:
interpolated states of a looping and a one-shot clip (times past the end and before the start included),
forward kinematics, Φ, and the env's reset states (clamping of acrobatic poses and rates, the floor lift
and the Φ history that follows them). No simulator is needed: it runs on the C backend's env.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from amprl.builder import build_env
from amprl.config import Config
from amprl.env.device_library import DeviceMotionLibrary

from tests.conftest import FIXTURES


@pytest.fixture(scope="module")
def libs():
    clips = [str(FIXTURES / "deepmimic/motions/humanoid3d_walk.txt"), str(FIXTURES / "deepmimic/motions/humanoid3d_backflip.txt"),
             str(FIXTURES / "deepmimic/motions/humanoid3d_roll.txt")]
    env = build_env(Config.load(overrides=["env.num_envs=2", f"motion.clips={clips}"]))
    return env, DeviceMotionLibrary(env.motion_lib, env, torch.device("cpu"))


def draws(env, n=400, seed=0):
    rng = np.random.default_rng(seed)
    lib = env.motion_lib
    mids = rng.integers(0, len(lib.motions), n)
    times = rng.uniform(-0.3, 1.2, n) * lib.lengths[mids]  # outside [0, length] too: wrap cycles and clamping
    return mids, times


def test_states_kinematics_and_features_equal_the_host_library(libs):
    env, dev = libs
    assert [m.loop for m in env.motion_lib.motions].count("wrap") >= 1  # both kinds of clip are in the table
    mids, times = draws(env)
    qpos, qvel = env.motion_lib.qpos_qvel(mids, times)
    dq, dv = dev.qpos_qvel(torch.as_tensor(mids), torch.as_tensor(times))
    np.testing.assert_allclose(dq.numpy(), qpos, atol=1e-9)
    np.testing.assert_allclose(dv.numpy(), qvel, atol=1e-9)
    xpos, xmat = env.character.forward_kinematics(qpos[:, 0:3], qpos[:, 3:7], qpos[:, 7:])
    dx, dm = dev.forward_kinematics(dq)
    np.testing.assert_allclose(dx.numpy(), xpos, atol=1e-9)
    np.testing.assert_allclose(dm.numpy(), xmat, atol=1e-9)
    np.testing.assert_allclose(dev.lowest_z(dx, dm).numpy(), env.character.geoms_lowest_z(qpos).min(axis=1), atol=1e-9)
    phi = env.motion_lib.amp_obs(mids, times, 1, env.dt)
    np.testing.assert_allclose(dev.amp_features(dq, dv).numpy(), phi, atol=2e-5, rtol=1e-5)


def test_reset_states_equal_the_host_envs_clamped_lifted_states_and_their_history(libs):
    env, dev = libs
    H, dt = env.cfg.num_amp_obs_steps, env.dt
    mids, times = draws(env, seed=1)
    times = np.clip(times, (H - 1) * dt, None)
    qpos, qvel, hist = env.reset_states_at(mids, times)
    dq, dv, dh = dev.reset_states_at(torch.as_tensor(mids), torch.as_tensor(times), H, dt, env.cfg.reset_max_dof_vel)
    c = env.character
    raw, raw_v = env.motion_lib.qpos_qvel(mids, times)
    clamped = np.any(np.clip(raw[:, 7:], c.dof_low, c.dof_high) != raw[:, 7:], axis=1)
    assert clamped.sum() >= 10 and (np.abs(raw_v[:, 6:]) > env.cfg.reset_max_dof_vel).any()  # the rules are exercised
    assert (qpos[:, 2] != raw[:, 2]).sum() >= 5  # some poses were lifted out of the floor
    np.testing.assert_allclose(dq.numpy(), qpos, atol=2e-6)
    np.testing.assert_allclose(dv.numpy(), qvel, atol=2e-5)
    np.testing.assert_allclose(dh.numpy(), hist, atol=2e-5, rtol=1e-5)


def test_sampling_follows_the_clip_weights_and_leaves_room_for_the_history(libs):
    env, dev = libs
    gen = torch.Generator().manual_seed(0)
    mids = dev.sample_motions(30000, gen)
    share = np.bincount(mids.numpy(), minlength=3) / 30000
    np.testing.assert_allclose(share, env.motion_lib.weights, atol=0.015)
    t = dev.sample_times(mids, gen, tail=0.5)
    assert (t >= 0).all() and (t <= dev.lengths[mids] - 0.5).all()
