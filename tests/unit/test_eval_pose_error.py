"""The paper's pose error (Eq. 10) along a DTW alignment, on hand-computed cases."""

import numpy as np
import pytest

from amprl.eval import dtw_mean_cost, pose_error_matrix, reference_body_positions, root_relative


@pytest.mark.parametrize("cost,expect", [
    # best path (0,0)→(1,1)→(1,2): total 3 over 3 cells (÷ rows would give 1.5, ÷ rows+cols 0.6)
    ([[1, 3, 9], [9, 1, 1]], 1.0),
    # a single row: the path must visit every column
    ([[2, 4, 6]], 4.0),
    # the diagonal is expensive, the detour below it is cheap: (0,0)→(1,0)→(2,1)→(2,2)
    ([[0, 8, 8], [0, 8, 8], [8, 0, 0]], 0.0),
    # every path must pay the corners: 1 + 5 = 6 over (0,0)→(1,1) = 2 cells
    ([[1, 7], [7, 5]], 3.0),
])
def test_dtw_mean_cost_on_hand_computed_cases(cost, expect):
    assert dtw_mean_cost(np.array(cost, dtype=float)) == pytest.approx(expect)


def test_dtw_mean_cost_divides_by_the_cells_of_the_chosen_path():
    # the middle of the diagonal is blocked: the best path (0,0)(0,1)(1,2)(2,2) costs 0+1+1+0 = 2 over
    # 4 cells → 0.5 (÷ rows gives 0.67, and the diagonal's own mean 10/3)
    cost = np.array([[0, 1, 9], [9, 10, 1], [9, 9, 0]], dtype=float)
    assert dtw_mean_cost(cost) == pytest.approx(0.5)


@pytest.fixture(scope="module")
def walk_env():
    from amprl.config import Config
    from amprl.builder import build_env

    return build_env(Config.load(overrides=["env.num_envs=1"]))


def test_a_time_shifted_copy_of_the_clip_has_zero_pose_error(walk_env):
    ref = root_relative(reference_body_positions(walk_env, 0, 0.2, 60))
    late = np.concatenate([np.repeat(ref[:1], 8, axis=0), ref])  # starts 8 frames late, then the same motion
    slow = np.repeat(ref, 2, axis=0)  # the same motion at half speed
    frame_by_frame = np.linalg.norm(late[:60] - ref, axis=-1).mean()
    assert frame_by_frame > 0.02  # a per-frame mean calls this wrong …
    assert dtw_mean_cost(pose_error_matrix(late, ref)) == pytest.approx(0.0, abs=1e-12)  # … DTW does not
    assert dtw_mean_cost(pose_error_matrix(slow, ref)) == pytest.approx(0.0, abs=1e-12)


def test_pose_error_is_root_relative_and_in_metres(walk_env):
    ref = root_relative(reference_body_positions(walk_env, 0, 0.0, 10))
    moved = reference_body_positions(walk_env, 0, 0.0, 10) + np.array([3.0, -2.0, 0.0])  # translated
    assert dtw_mean_cost(pose_error_matrix(root_relative(moved), ref)) == pytest.approx(0.0, abs=1e-9)
    bent = ref.copy()
    bent[:, 1:] += np.array([0.0, 0.0, 0.1])  # every non-root body 10 cm higher: 14/15 of them moved
    assert dtw_mean_cost(pose_error_matrix(bent, ref)) == pytest.approx(0.1 * 14 / 15, rel=1e-6)


def test_the_heading_free_error_forgives_a_character_turned_away_from_the_clip_and_nothing_else(walk_env):
    """Eq. 10 in world axes charges a copy of the clip turned 40° about the vertical; taken in each frame's own
    heading frame it is 0, while a bent pose costs the same in both."""
    from amprl import rotations as rot
    from amprl.eval import heading_relative

    x, q = reference_body_positions(walk_env, 0, 0.0, 30, with_root_quat=True)
    turn = rot.about_z(np.full(30, np.radians(40.0)))
    turned_x = rot.rotate(np.repeat(turn[:, None], x.shape[1], axis=1), x)
    turned_q = rot.mul(turn, q)
    world = dtw_mean_cost(pose_error_matrix(root_relative(turned_x), root_relative(x)))
    free = dtw_mean_cost(pose_error_matrix(heading_relative(turned_x, turned_q), heading_relative(x, q)))
    assert world > 0.1 and free == pytest.approx(0.0, abs=1e-9)
    bent = turned_x.copy()
    bent[:, 1:] += np.array([0.0, 0.0, 0.1])  # every non-root body 10 cm higher
    assert dtw_mean_cost(pose_error_matrix(heading_relative(bent, turned_q), heading_relative(x, q))) == pytest.approx(
        0.1 * 14 / 15, rel=1e-6)


def test_fixed_horizon_pose_error_counts_the_frames_after_a_fall(tmp_path):
    """pose_error_horizon_m scores every episode over the same first H steps: equal to pose_error_m
    when every episode lasts exactly H; larger when the character has fallen before H and lies there."""
    from amprl.config import Config
    from amprl.eval import evaluate
    from amprl.train import new_run

    cfg = Config.load(overrides=["env.num_envs=4", "ppo.hidden=[32]", "amp.hidden=[32]", "env.episode_steps=120"])
    run = tmp_path / "run"
    with new_run(cfg, run) as trainer:
        trainer.save()
    limp = lambda o: np.full((len(o), trainer.dims.action_dim), -1.0)  # noqa: E731  (every joint at its limit: falls)
    short = evaluate(run, episodes=4, max_steps=5, horizon=5, policy_override=limp)  # the 5-step grace: none fall
    assert short["episode_length"] == 5 and short["horizon_steps"] == 5 and short["episode_steps"] == 5
    assert short["pose_error_horizon_m"] == pytest.approx(short["pose_error_m"], abs=1e-12)
    fell = evaluate(run, episodes=4, horizon=120, policy_override=limp)
    assert fell["fall_rate"] == 1.0 and fell["episode_length"] < 60
    assert fell["pose_error_horizon_m"] > fell["pose_error_m"] + 0.05  # the fallen frames count, and they are far off
    # the style measure: the first 5 steps from RSI (dataset poses going limp, 0.21 m) are nearer the dataset
    # than the whole fall and the lying on the floor (0.36 m)
    assert 0 < short["nearest_pose_m"] < fell["nearest_pose_m"]
    full = evaluate(run, episodes=1, horizon=1000)
    assert full["horizon_steps"] == 120 and full["episode_steps"] == 120  # at most the time limit, the run's


def test_nearest_pose_is_zero_for_a_dataset_pose_turned_and_moved_anywhere(walk_env):
    from amprl import rotations as rot
    from amprl.eval import dataset_poses, heading_relative, nearest_pose_distance

    m = walk_env.motion_lib.motions[0]
    xpos, _ = walk_env.character.forward_kinematics(m.qpos[:, :3], m.qpos[:, 3:7], m.qpos[:, 7:])
    yaw = np.random.default_rng(0).uniform(-np.pi, np.pi, len(xpos))
    turn = rot.about_z(yaw)
    moved = rot.rotate(turn[:, None, :], xpos[:, 1:]) + np.array([3.0, -2.0, 0.0])  # turned about z, then moved
    sim = heading_relative(moved, rot.mul(turn, m.qpos[:, 3:7]))
    assert nearest_pose_distance(sim, dataset_poses(walk_env)) == pytest.approx(0.0, abs=1e-9)


def test_nearest_pose_is_the_smallest_eq10_cost_over_all_dataset_frames(walk_env):
    from amprl.eval import dataset_poses, nearest_pose_distance

    data = dataset_poses(walk_env)
    rng = np.random.default_rng(1)
    sim = data[rng.integers(0, len(data), 5)] * 1.2 + rng.normal(0, 0.02, (5, data.shape[1], 3))  # not in the data
    brute = [min(np.linalg.norm(s - d, axis=-1).mean() for d in data) for s in sim]
    got = nearest_pose_distance(sim, data, chunk=2)
    assert np.all(got > 0.01)
    np.testing.assert_allclose(got, brute, rtol=1e-12)
