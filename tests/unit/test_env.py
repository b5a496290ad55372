"""The batched character env: determinism, RSI parity, termination vs truncation, stability, errors."""

import mujoco
import numpy as np
import pytest

from amprl import rotations as rot
from amprl.config import EnvConfig, TaskConfig
from amprl.env.env import CharacterEnv
from amprl.errors import AmprlError, ConfigError
from amprl.motion.io import load_motion
from amprl.motion.library import MotionLibrary
from amprl.motion.synth import synth_walk


@pytest.fixture(scope="module")
def walk_lib(character):
    return MotionLibrary([synth_walk(character=character)], character=character)


def make(lib, task="style", **env):
    return CharacterEnv(EnvConfig(**{"num_envs": 8, **env}), TaskConfig(name=task), lib, seed=7)


def stand_actions(env):
    """Normalised actions whose PD targets are the neutral pose (all joint angles 0)."""
    a = (np.clip(0.0, env.character.dof_low, env.character.dof_high) - env.action_mid) / env.action_half
    return np.tile(a, (env.num_envs, 1))


def test_same_seed_same_rollout(walk_lib):
    runs = []
    for _ in range(2):
        env = make(walk_lib, task="heading")
        obs, _ = env.reset(seed=3)
        rng = np.random.default_rng(0)
        trace = [obs]
        for _ in range(60):  # long enough for several falls and resets
            obs, r, te, tr, info = env.step(rng.uniform(-1, 1, (env.num_envs, env.action_dim)))
            trace += [obs, r, te, info["amp_obs"]]
        runs.append(trace)
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def test_reset_state_phi_from_simulator_equals_library(walk_lib):
    env = make(walk_lib, num_envs=32)
    env.reset(seed=1)
    phi_sim = env.amp_features()
    phi_lib = env.amp_hist[:, -1]  # the library's Φ at the sampled time
    np.testing.assert_allclose(phi_sim, phi_lib, atol=1e-5)


def test_reset_lifts_reference_poses_that_are_deep_in_the_floor(fixtures, character):
    run = load_motion(fixtures / "deepmimic/motions/humanoid3d_run.txt", character)  # feet to -6.8 cm
    env = make(MotionLibrary([run], character=character), num_envs=64)
    env.reset(seed=0)
    low = character.geoms_lowest_z(env.qpos[:, : character.nq]).min(axis=1)
    assert low.min() >= -0.0100001
    np.testing.assert_allclose(env.amp_features(), env.amp_hist[:, -1], atol=1e-5)  # history corrected


def test_default_pose_probability(walk_lib, character):
    env = make(walk_lib, default_pose_prob=1.0)
    env.reset(seed=0)
    np.testing.assert_allclose(env.qpos[:, 7:35], 0.0, atol=1e-12)
    np.testing.assert_allclose(env.qpos[:, 2], character.neutral_qpos()[2])


def test_standing_character_is_not_terminated_and_truncates_at_the_time_limit(walk_lib):
    env = make(walk_lib, default_pose_prob=1.0, episode_steps=60)
    env.reset(seed=0)
    a = stand_actions(env)
    for t in range(1, 61):
        obs, r, te, tr, info = env.step(a)
        assert not te.any(), f"terminated while standing at step {t}"
        if t < 60:
            assert not tr.any()
    assert tr.all()
    ep = info["episodes"]
    assert np.all(ep["length"] == 60) and not ep["terminated"].any()
    np.testing.assert_array_equal(info["final_obs"][0, :5] != 0, True)  # the last obs, not the reset one
    assert np.all(env.episode_step == 0)  # auto-reset happened


def test_pushed_over_character_is_terminated_not_truncated(walk_lib, character):
    env = make(walk_lib, default_pose_prob=1.0, episode_steps=300)
    env.reset(seed=0)
    a = stand_actions(env)
    torso = character.body_id("torso")
    ended = np.zeros(env.num_envs, dtype=bool)
    for t in range(90):
        for d in env.datas:
            d.xfrc_applied[torso, :3] = [600.0, 0, 0] if t < 10 else 0.0
        obs, r, te, tr, info = env.step(a)
        assert not tr.any()
        ended |= te
        if ended.all():
            break
    assert ended.all()
    assert t > env.cfg.termination_grace_steps


def test_early_termination_can_be_switched_off(walk_lib, character):
    env = make(walk_lib, default_pose_prob=1.0, early_termination=False, episode_steps=300)
    env.reset(seed=0)
    qpos = character.neutral_qpos()
    qpos[2] = 0.15
    qpos[3:7] = rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2)  # lying on the floor
    for i in range(env.num_envs):
        env.set_state(i, qpos, np.zeros(character.nv))
    for _ in range(20):
        _, _, te, _, _ = env.step(stand_actions(env))
        assert not te.any()
    assert env.fallen.any()  # it is touching the ground, just not terminated


def test_ten_thousand_random_steps_stay_stable(fixtures, character):
    clips = [synth_walk(character=character)] + [
        load_motion(fixtures / f"deepmimic/motions/humanoid3d_{c}.txt", character) for c in ("run", "roll", "spinkick")
    ]
    env = make(MotionLibrary(clips, character=character), num_envs=32)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    unstable = 0
    for _ in range(10_000 // 32 + 1):
        obs, r, te, tr, info = env.step(rng.uniform(-1, 1, (32, env.action_dim)))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(info["amp_obs"]))
        if "episodes" in info:
            unstable += int(info["episodes"]["unstable"].sum())
        for d in env.datas:
            assert d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0
    assert unstable == 0


def test_action_mapping_covers_each_joint_range(walk_lib):
    env = make(walk_lib, num_envs=3)
    env.reset(seed=0)
    a = np.stack([-np.ones(env.action_dim), np.zeros(env.action_dim), 2 * np.ones(env.action_dim)])
    env.step(a)
    c = env.character
    order = c.actuator_dof
    np.testing.assert_allclose(env.datas[0].ctrl, c.dof_low[order])
    np.testing.assert_allclose(env.datas[1].ctrl, 0.5 * (c.dof_low + c.dof_high)[order])
    np.testing.assert_allclose(env.datas[2].ctrl, c.dof_high[order])  # clipped to +1


def test_bad_actions_are_clear_errors_and_leave_the_state_alone(walk_lib):
    env = make(walk_lib, num_envs=2)
    env.reset(seed=0)
    before = env.qpos.copy()
    with pytest.raises(AmprlError, match=r"actions must have shape \[2, 28\].*got \[2, 27\]"):
        env.step(np.zeros((2, 27)))
    bad = np.zeros((2, 28))
    bad[1, 4] = np.nan
    with pytest.raises(AmprlError, match=r"NaN/inf for env\(s\) \[1\]"):
        env.step(bad)
    np.testing.assert_array_equal(env.qpos, before)
    env2 = make(walk_lib, num_envs=2, action_nan="zero")
    env2.reset(seed=0)
    obs, *_ = env2.step(bad)
    assert np.all(np.isfinite(obs))


def test_bad_configuration_is_named(walk_lib, fixtures):
    with pytest.raises(ConfigError, match="unknown task 'juggle'"):
        from amprl.tasks import make_task

        make_task("juggle")
    with pytest.raises(Exception, match="name"):
        TaskConfig(name="juggle")
    with pytest.raises(ConfigError, match="does not match control_hz"):
        make(walk_lib, sim_substeps=5)
    with pytest.raises(AmprlError, match="positive sum"):
        MotionLibrary(walk_lib.motions, weights=[0.0])
    with pytest.raises(AmprlError, match="quadruped"):
        MotionLibrary.from_paths([fixtures / "amp_for_hardware_a1/mocap_motions/pace0.txt"])


def test_body_velocities_and_com_velocity_match_mujoco(walk_lib, character):
    env = make(walk_lib, num_envs=4)
    env.reset(seed=2)
    rng = np.random.default_rng(1)
    for _ in range(3):
        env.step(rng.uniform(-1, 1, (4, env.action_dim)))
    from amprl.env.observations import body_linear_velocity

    lin = body_linear_velocity(env.xpos, env.cvel, env.com)
    for i, d in enumerate(env.datas):
        np.testing.assert_allclose(env.com[i], d.subtree_com[1], atol=1e-10)
        for b in range(1, 16):
            v = np.zeros(6)
            mujoco.mj_objectVelocity(env.model, d, mujoco.mjtObj.mjOBJ_XBODY, b, v, 0)  # body frame origin
            np.testing.assert_allclose(lin[i, b - 1], v[3:], atol=1e-9)
            np.testing.assert_allclose(env.cvel[i, b - 1, :3], v[:3], atol=1e-9)
        mujoco.mj_subtreeVel(env.model, d)
        np.testing.assert_allclose(env.com_vel[i], d.subtree_linvel[1], atol=1e-9)


def test_observation_layout(walk_lib, character):
    env = make(walk_lib, num_envs=2, default_pose_prob=1.0)
    obs, info = env.reset(seed=0)
    assert obs.shape == (2, 223) and obs.dtype == np.float32
    assert info["amp_obs"].shape == (2, 210)
    np.testing.assert_allclose(obs[:, 0], env.qpos[:, 2], atol=1e-6)  # root height
    np.testing.assert_allclose(obs[:, 43:49], [[1, 0, 0, 0, 0, 1]] * 2, atol=1e-6)  # root rotation, upright


def test_auto_early_termination_is_off_for_contact_rich_clips_only(fixtures, character):
    roll = load_motion(fixtures / "deepmimic/motions/humanoid3d_roll.txt", character)
    walk = load_motion(fixtures / "deepmimic/motions/humanoid3d_walk.txt", character)
    run = load_motion(fixtures / "deepmimic/motions/humanoid3d_run.txt", character)  # feet deep, shins near the floor
    env = make(MotionLibrary([roll, walk, run], character=character), num_envs=16)
    np.testing.assert_array_equal(env.clip_contact_rich, [True, False, False])
    env.reset(seed=0)
    np.testing.assert_array_equal(env.termination_enabled(), env.reset_motion_id != 0)
    env.reset_time[env.reset_motion_id == 0] = 0.0  # (the roll's exemption lasts its whole length: 10 steps pass)
    qpos = character.neutral_qpos()
    qpos[2] = 0.15
    qpos[3:7] = rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2)  # lying on the floor
    for i in range(env.num_envs):
        env.set_state(i, qpos, np.zeros(character.nv))
    env.episode_step[:] = env.cfg.termination_grace_steps + 1
    enabled = env.termination_enabled()
    assert enabled.any() and not enabled.all()
    ended = np.zeros(env.num_envs, dtype=bool)
    for _ in range(10):
        _, _, te, _, _ = env.step(stand_actions(env))
        ended |= te & ~ended
        if ended[enabled].all():
            break
    np.testing.assert_array_equal(ended, enabled)


def test_a_roll_started_episode_may_touch_the_ground_only_until_its_clip_ends(fixtures, character):
    """auto: lying on the floor ends a roll-started episode at the first step past the clip's end (the
    remaining clip time from where the episode began), not before and not never."""
    roll = load_motion(fixtures / "deepmimic/motions/humanoid3d_roll.txt", character)
    walk = load_motion(fixtures / "deepmimic/motions/humanoid3d_walk.txt", character)
    env = make(MotionLibrary([roll, walk], character=character), num_envs=4, episode_steps=100)
    env.auto_reset = False
    env.reset(seed=0)
    left = np.array([7, 11, 16, 40])  # control steps of the roll left after each episode's start
    env.reset_motion_id[:] = [0, 0, 0, 1]  # the last episode began in the walk: it ends at the grace period
    env.reset_time[:] = roll.length - (left + 0.5) * env.dt
    qpos = character.neutral_qpos()
    qpos[2] = 0.15
    qpos[3:7] = rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2)  # lying on the floor
    for i in range(env.num_envs):
        env.set_state(i, qpos, np.zeros(character.nv))
    ended_at = np.zeros(env.num_envs, dtype=int)
    for step in range(1, 30):
        _, _, te, _, _ = env.step(stand_actions(env))
        assert step < 3 or env.fallen.all(), step  # (on the floor from the third step: every step a fall but for the rule)
        ended_at[te & (ended_at == 0)] = step
        if (ended_at > 0).all():
            break
    np.testing.assert_array_equal(ended_at, [8, 12, 17, env.cfg.termination_grace_steps + 1])
