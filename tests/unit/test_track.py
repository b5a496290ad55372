"""The motion-tracking task (amprl.tasks.track): DeepMimic's imitation reward term by term, the phase, the per-cycle
root sync, the clip's end, the optional deviation termination, and the joint weights of both characters."""

from __future__ import annotations

import json

import numpy as np
import pytest

import amprl.character.deepmimic_mjcf as dm
from amprl import rotations as rot
from amprl.builder import build_env
from amprl.character import load_character
from amprl.character.deepmimic_file import load_character_file
from amprl.config import Config
from amprl.errors import ConfigError
from amprl.tasks.track import JointWeights, euler_xyz_body_rates, imitation_reward, imitation_terms, track_state
from tests.conftest import FIXTURES

WALK = FIXTURES / "deepmimic" / "motions" / "humanoid3d_walk.txt"
SPINKICK = FIXTURES / "deepmimic" / "motions" / "humanoid3d_spinkick.txt"
DOG = FIXTURES / "deepmimic_dog3d"


def track_env(clip=WALK, n=4, *sets):
    cfg = Config.load(overrides=["task.name=track", f'motion.clips=["{clip}"]', f"env.num_envs={n}", *sets])
    return build_env(cfg, seed=0)


def state_of(env):
    c = env.character
    return track_state(c, env.qpos, env.qvel, env.xpos[:, c.key_body_ids - 1], env.com_vel)


@pytest.fixture(scope="module")
def walk_env():
    env = track_env()
    env.reset(seed=0)
    return env


def test_the_humanoid_weights_are_humanoid3d_diff_weights_normalised_over_its_15_joints():
    raw = json.loads((FIXTURES / "deepmimic" / "characters" / "humanoid3d.txt").read_text())["Skeleton"]["Joints"]
    dm_weights = {("abdomen" if j["Name"] == "chest" else j["Name"]): j["DiffWeight"] for j in raw}
    c = load_character()
    w = JointWeights.of(c)
    assert w.num_joints == 15
    total = sum(dm_weights.values())
    assert w.root == pytest.approx(dm_weights["root"] / total)
    by_group = {g.name: g for g in c.joints}
    for k, dofs in enumerate(c.spherical_dofs.tolist()):
        name = next(n for n, g in by_group.items() if list(g.dofs) == dofs)
        assert w.spherical[k] == pytest.approx(dm_weights[name] / total)
    for k, d in enumerate(c.hinge_dofs.tolist()):
        name = next(n for n, g in by_group.items() if g.dofs == (d,))
        assert w.hinge[k] == pytest.approx(dm_weights[name] / total)
    assert w.root + w.spherical.sum() + w.hinge.sum() == pytest.approx(1.0)  # (the wrists are fixed: weight 0)


def test_the_character_is_paid_one_where_it_is_the_reference_and_less_for_each_kind_of_error(walk_env):
    env = walk_env
    env.task.post_step(env)
    assert np.allclose(env.task.reward(env), 1.0, atol=1e-4)  # RSI: the state is the clip's, up to interpolation
    sim = state_of(env)
    w = env.task.weights
    assert np.allclose(imitation_reward(sim, sim, w), 1.0)
    knee = 0  # first hinge: a knee or elbow rotated by 0.3 rad costs w_j · 0.3² of pose error, nothing else
    bent = sim._replace(hinge_pos=sim.hinge_pos + np.eye(len(w.hinge))[knee] * 0.3)
    e = imitation_terms(bent, sim, w)
    assert e["pose"] == pytest.approx(np.full(env.num_envs, w.hinge[knee] * 0.09))
    assert np.allclose(e["vel"], 0) and np.allclose(e["end"], 0) and np.allclose(e["root"], 0)
    r = imitation_reward(bent, sim, w)
    assert r == pytest.approx(1 - 0.5 * (1 - np.exp(-2.0 * w.hinge[knee] * 0.09)))  # s_p = 2/15 · 15
    # a spherical joint turned about its last Euler axis by 0.2 rad: an angle of exactly 0.2 between the rotations
    turned = sim.sph_rot.copy()
    turned[:, 1] = turned[:, 1] @ rot.axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), np.full(env.num_envs, 0.2))
    assert imitation_terms(sim._replace(sph_rot=turned), sim, w)["pose"] == pytest.approx(
        np.full(env.num_envs, w.spherical[1] * 0.04), rel=1e-6)
    moved = sim._replace(root_pos=sim.root_pos + [0.1, 0.0, 0.0], key_pos=sim.key_pos + [0.1, 0.0, 0.0])
    e = imitation_terms(moved, sim, w)  # the whole body shifted: root error 0.01, end effectors root-relative: 0
    assert e["root"] == pytest.approx(np.full(env.num_envs, 0.01)) and np.allclose(e["end"], 0, atol=1e-12)
    fast = sim._replace(com_vel=sim.com_vel + [1.0, 0.0, 0.0])
    assert imitation_reward(fast, sim, w) == pytest.approx(1 - 0.1 * (1 - np.exp(-10 * 0.1)))


def test_euler_rates_become_the_child_frames_angular_velocity():
    rng = np.random.default_rng(0)
    angles, rates = rng.uniform(-1, 1, (5, 3)), rng.uniform(-2, 2, (5, 3))
    h = 1e-6
    r0, r1 = rot.euler_xyz_to_matrix(angles - h * rates), rot.euler_xyz_to_matrix(angles + h * rates)
    skew = np.swapaxes(rot.euler_xyz_to_matrix(angles), -1, -2) @ (r1 - r0) / (2 * h)  # Rᵀ Ṙ = [ω]×
    omega = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=1)
    assert np.allclose(euler_xyz_body_rates(angles, rates), omega, atol=1e-6)


def test_the_phase_is_observed_and_advances_with_the_clip(walk_env):
    env = walk_env
    env.reset(seed=1)
    length = env.motion_lib.lengths[0]
    expected = np.mod(env.reset_time / length, 1.0)
    obs, *_ = env.step(np.zeros((env.num_envs, env.action_dim)))
    assert obs.shape[1] == env.obs_dim and np.allclose(obs[:, -1], np.mod(expected + env.dt / length, 1.0), atol=1e-6)


def test_a_new_cycle_moves_the_reference_root_onto_the_characters(walk_env):
    env = walk_env
    env.reset(seed=2)
    length = env.motion_lib.lengths[0]
    env.reset_time[:] = length - 0.5 * env.dt  # the next step crosses into the second cycle
    env.task.reset(env, np.arange(env.num_envs))
    env.step(np.zeros((env.num_envs, env.action_dim)))
    qpos_ref = env.task._ref_now[0]
    assert np.allclose(qpos_ref[:, :2], env.qpos[:, :2])  # synced this step (x, y; not the height)
    assert np.all(env.task.cycle == 1)


def test_a_clip_that_does_not_loop_ends_the_episode_as_a_truncation_not_a_fall(tmp_path):
    clip = json.loads(SPINKICK.read_text())  # (DeepMimic's clips all loop, spinkick too: a copy that does not)
    clip["Loop"] = "none"
    (tmp_path / "spinkick_once.txt").write_text(json.dumps(clip))
    env = track_env(tmp_path / "spinkick_once.txt", 2, "env.early_termination=false")
    env.reset(seed=0)
    assert env.motion_lib.motions[0].loop == "none"
    env.reset_time[:] = env.motion_lib.lengths[0] - 1.5 * env.dt
    _, _, term, trunc, _ = env.step(np.zeros((2, env.action_dim)))
    assert not trunc.any()
    _, _, term, trunc, info = env.step(np.zeros((2, env.action_dim)))
    assert trunc.all() and not term.any() and not info["episodes"]["terminated"].any()


def test_the_deviation_limit_ends_episodes_that_leave_the_reference_as_failures():
    env = track_env(WALK, 2, "task.track_termination_distance=0.05", "env.early_termination=false")
    env.reset(seed=0)
    ended = np.zeros(2, dtype=bool)
    for _ in range(30):  # with zero actions (PD targets mid-range) the pose leaves the clip's within a second
        _, _, term, _, _ = env.step(np.zeros((2, env.action_dim)))
        ended |= term
    assert ended.all()
    free = track_env(WALK, 2, "env.early_termination=false")
    free.reset(seed=0)
    assert not any(free.step(np.zeros((2, free.action_dim)))[2].any() for _ in range(30))


def test_track_needs_reference_state_initialisation():
    with pytest.raises(ConfigError, match="default_pose_prob"):
        track_env(WALK, 2, "env.default_pose_prob=0.5")


def test_the_converted_dog_carries_its_weights_and_an_old_mapping_is_one_line(tmp_path):
    out, side = dm.write_character(load_character_file(DOG / "characters" / "dog3d.txt",
                                                       DOG / "controllers" / "dog3d_rot_ctrl.txt"), tmp_path / "dog3d.xml")
    w = JointWeights.of(load_character(str(out)))
    assert w.num_joints == 23 and w.root + w.spherical.sum() + w.hinge.sum() == pytest.approx(1.0)
    assert w.root == pytest.approx(1.0 / 7.05)  # dog3d.txt's DiffWeights sum to 7.05
    m = json.loads(side.read_text())
    del m["root"]["diff_weight"]
    old = tmp_path / "old" / "dog3d.xml"
    old.parent.mkdir()
    old.write_text(out.read_text())
    (old.parent / side.name).write_text(json.dumps(m))
    with pytest.raises(ConfigError, match="convert again"):
        JointWeights.of(load_character(str(old)))
