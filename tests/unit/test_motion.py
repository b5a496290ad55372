"""Motion sampling by time, looping, velocities, and the multi-clip library."""

import numpy as np
import pytest

from amprl import rotations as rot
from amprl.errors import AmprlError
from amprl.features import amp_features
from amprl.motion.io import load_motion
from amprl.motion.library import MotionLibrary
from amprl.motion.motion import Motion, compute_qvel


@pytest.fixture(scope="module")
def walk(fixtures, character):
    return load_motion(fixtures / "deepmimic/motions/humanoid3d_walk.txt", character)


@pytest.fixture(scope="module")
def roll(fixtures, character):
    return load_motion(fixtures / "deepmimic/motions/humanoid3d_roll.txt", character)


def test_sampling_at_frame_times_returns_the_frames(roll):
    qpos, qvel = roll.qpos_qvel_at(roll.times[:-1])
    np.testing.assert_allclose(qpos, roll.qpos[:-1], atol=1e-12)
    np.testing.assert_allclose(qvel, roll.qvel[:-1], atol=1e-12)


def test_resampling_is_by_time_across_an_irregular_frame(roll):
    i = int(np.argmax(np.diff(roll.times)))  # the 0.0327 s frame
    t = roll.times[i] + 0.25 * (roll.times[i + 1] - roll.times[i])
    qpos, _ = roll.qpos_qvel_at([t])
    expect = roll.qpos[i, 7:] + 0.25 * (roll.qpos[i + 1, 7:] - roll.qpos[i, 7:])
    np.testing.assert_allclose(qpos[0, 7:], expect, atol=1e-12)
    uniform = roll.resampled(30.0)
    assert np.allclose(np.diff(uniform.times), uniform.times[1])
    assert uniform.length == pytest.approx(roll.length)


def test_wrap_clip_repeats_with_root_advanced_by_the_cycle_offset(walk):
    t = np.array([0.1, 0.5, 1.0])
    q0, v0 = walk.qpos_qvel_at(t)
    q2, v2 = walk.qpos_qvel_at(t + 2 * walk.length)
    np.testing.assert_allclose(q2[:, 3:], q0[:, 3:], atol=1e-12)
    np.testing.assert_allclose(q2[:, :3], q0[:, :3] + 2 * walk.cycle_offset, atol=1e-12)
    np.testing.assert_allclose(v2, v0, atol=1e-12)
    assert walk.cycle_offset[2] == 0.0
    assert walk.cycle_offset[0] == pytest.approx(1.24, abs=0.02)  # +1.24 m per cycle (fixtures README)


def test_none_clip_clamps(fixtures, character):
    m = load_motion(fixtures / "amp_humanoid/motions/amp_humanoid_run.npy", character)
    q, _ = m.qpos_qvel_at([m.length + 5.0, -1.0])
    np.testing.assert_allclose(q[0], m.qpos[-1])
    np.testing.assert_allclose(q[1], m.qpos[0])


def _spinning_clip(character, axis, rate, speed, n=31, fps=30.0):
    times = np.arange(n) / fps
    qpos = np.zeros((n, character.nq))
    qpos[:, 0] = speed * times
    qpos[:, 2] = 0.9
    tilt = rot.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.full(n, 0.3))
    spin = rot.from_axis_angle(axis, rate * times)
    qpos[:, 3:7] = rot.mul(spin, tilt)
    qpos[:, 7:] = 0.4 * np.sin(2 * times)[:, None]
    return times, qpos


def test_velocities_are_consistent_with_the_poses(character):
    axis = np.array([0.0, 0.6, 0.8])
    times, qpos = _spinning_clip(character, axis, rate=2.0, speed=1.5)
    qvel = compute_qvel(times, qpos)
    np.testing.assert_allclose(qvel[:, 0], 1.5, atol=1e-9)
    world = rot.rotate(qpos[:, 3:7], qvel[:, 3:6])  # stored local, as MuJoCo's free joint
    np.testing.assert_allclose(world, np.broadcast_to(2.0 * axis, world.shape), atol=1e-9)
    # joint rates: central differences of 0.4 sin(2t), second-order accurate
    np.testing.assert_allclose(qvel[1:-1, 6], 0.8 * np.cos(2 * times[1:-1]), atol=2e-3)


def test_a_clip_needs_two_increasing_frames(character):
    with pytest.raises(AmprlError, match="at least 2 frames"):
        Motion("x", np.zeros(1), np.zeros((1, 35)), np.zeros((1, 34)), "none")
    with pytest.raises(AmprlError, match="strictly increase"):
        Motion("x", np.array([0.0, 0.0]), np.zeros((2, 35)), np.zeros((2, 34)), "none")


def test_library_samples_clips_by_weight(walk, roll, character):
    lib = MotionLibrary([walk, roll], weights=[3, 1], character=character)
    ids = lib.sample_motions(20000, np.random.default_rng(0))
    assert np.mean(ids == 0) == pytest.approx(0.75, abs=0.02)
    with pytest.raises(AmprlError, match="non-negative"):
        MotionLibrary([walk], weights=[-1])
    with pytest.raises(AmprlError, match="at least one clip"):
        MotionLibrary([])


def test_amp_obs_pairs_are_phi_at_t_and_t_plus_dt(walk, roll, character):
    lib = MotionLibrary([walk, roll], character=character)
    rng = np.random.default_rng(0)
    obs = lib.sample_amp_obs(64, num_steps=2, dt=1 / 30, rng=rng)
    assert obs.shape == (64, 2 * lib.amp_feature_dim) and obs.dtype == np.float32
    ids = np.array([0, 1, 1])
    t = np.array([0.2, 0.7, 1.9])
    pair = lib.amp_obs(ids, t, 2, 1 / 30)
    first = amp_features(character, lib.state(ids, t))
    second = amp_features(character, lib.state(ids, t + 1 / 30))
    np.testing.assert_array_equal(pair, np.concatenate([first, second], axis=1))


def test_sampled_times_leave_room_for_the_history(fixtures, character):
    m = load_motion(fixtures / "amp_humanoid/motions/amp_humanoid_run.npy", character)
    lib = MotionLibrary([m], character=character)
    t = lib.sample_times(np.zeros(5000, dtype=int), np.random.default_rng(0), tail=0.1)
    assert t.min() >= 0 and t.max() <= m.length - 0.1
