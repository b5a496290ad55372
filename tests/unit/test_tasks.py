"""Task rewards against hand-computed values, goal observations in the heading frame, smoke runs."""

import math

import numpy as np
import pytest

from amprl import rotations as rot
from amprl.config import EnvConfig, TaskConfig
from amprl.env.env import CharacterEnv
from amprl.motion.library import MotionLibrary
from amprl.motion.synth import synth_walk
from amprl.tasks import TASK_NAMES
from amprl.tasks.dribble import dribble_reward
from amprl.tasks.heading import heading_reward
from amprl.tasks.location import location_reward
from amprl.tasks.obstacles import ObstaclesTask, generate_course
from amprl.tasks.strike import is_hit, sample_targets, strike_reward


@pytest.fixture(scope="module")
def lib(character):
    return MotionLibrary([synth_walk(character=character)], character=character)


def make(lib, task, n=4, **tcfg):
    return CharacterEnv(EnvConfig(num_envs=n), TaskConfig(name=task, **tcfg), lib, seed=0)


def test_heading_reward_eq11():
    r = heading_reward(np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([2.0, 1.0]), np.array([[1.5, 0.3, 0.0], [0.0, -1.0, 0.0]]))
    np.testing.assert_allclose(r, [math.exp(-0.25 * 0.5**2), math.exp(-0.25 * 2.0**2)])


def test_heading_reward_is_zero_unless_the_character_advances_along_the_goal_as_in_the_authors_code():
    d, v = np.array([[1.0, 0.0]] * 4), np.full(4, 1.0)
    com = np.array([[0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [-0.5, 0.0, 0.0], [0.0, 2.0, 0.0]])  # ahead, still, back, sideways
    np.testing.assert_allclose(heading_reward(d, v, com, zero_unless_advancing=True), [math.exp(-0.25 * 0.25), 0, 0, 0])
    assert heading_reward(d, v, com)[1] == pytest.approx(math.exp(-0.25))  # Eq. 11 as written pays standing still


def test_location_reward_eq12():
    r = location_reward(np.array([[3.0, 4.0], [0.2, 0.0]]), np.zeros((2, 2)),
                        np.array([[0.3, 0.4, 0.0], [0.0, 0.0, 0.0]]), 1.0)
    # 5 m away moving at 0.5 m/s towards it; 0.2 m away standing still (arrived: velocity term 1)
    np.testing.assert_allclose(r, [0.7 * math.exp(-12.5) + 0.3 * math.exp(-0.25), 0.7 * math.exp(-0.02) + 0.3])


def test_dribble_terms_eq13_to_16():
    root, com = np.array([[0.0, 0.0]]), np.array([[0.1, 0.0]])
    com_vel = np.array([[0.5, 0.0, 0.0]])
    ball, ball_vel = np.array([[1.0, 0.0]]), np.array([[0.0, 2.0, 0.0]])
    target = np.array([[1.0, 3.0]])
    r, (cv, cp, bv, bp) = dribble_reward(root, com, com_vel, ball, ball_vel, target)
    assert cv[0] == pytest.approx(math.exp(-1.5 * 0.5**2))  # d_ball = +x, moving 0.5 of 1 m/s
    assert cp[0] == pytest.approx(math.exp(-0.5 * 0.9**2))
    assert bv[0] == pytest.approx(1.0)  # ball moves towards the target at 2 ≥ 1 m/s
    assert bp[0] == pytest.approx(math.exp(-0.5 * 9.0))  # the ball's distance, not the com's
    assert r[0] == pytest.approx(0.1 * cv[0] + 0.1 * cp[0] + 0.3 * bv[0] + 0.5 * bp[0])


def test_dribble_code_rule_unsquared_ball_distance_and_success_bonus():
    """task.dribble_rule=code: r_bp on the un-squared distance; every term 1 once the ball is within the
    success radius of the target and the CoM within 2 m of the ball; otherwise the paper's terms."""
    root, com, com_vel = np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 3))
    ball = np.array([[1.0, 0.0], [1.0, 0.0], [2.5, 0.0]])
    target = np.array([[1.0, 3.0], [1.3, 0.0], [2.8, 0.0]])  # 3 m from the ball; 0.3 m (success); 0.3 m, CoM 2.5 m
    paper, (cv, cp, bv, bp) = dribble_reward(root, com, com_vel, ball, np.zeros((3, 3)), target)
    code, (ccv, ccp, cbv, cbp) = dribble_reward(root, com, com_vel, ball, np.zeros((3, 3)), target, rule="code",
                                                success_distance=0.5)
    assert bp[0] == pytest.approx(math.exp(-0.5 * 9.0)) and cbp[0] == pytest.approx(math.exp(-0.5 * 3.0))
    assert code[1] == pytest.approx(1.0) and paper[1] < 0.7  # the success bonus
    assert cbp[2] == pytest.approx(math.exp(-0.5 * 0.3)) and code[2] < 1.0  # near the target, the CoM too far
    np.testing.assert_allclose([ccv, ccp, cbv], [np.where([0, 1, 0], 1.0, x) for x in (cv, cp, bv)])
    assert code[0] == pytest.approx(0.1 * ccv[0] + 0.1 * ccp[0] + 0.3 * cbv[0] + 0.5 * cbp[0])


def test_strike_hit_criterion_and_reward_eq18():
    target = np.array([[1.0, 0.0, 1.0]] * 3)
    eff = np.array([[0.9, 0.0, 1.0], [0.9, 0.0, 1.0], [0.5, 0.0, 1.0]])
    vel = np.array([[2.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    np.testing.assert_array_equal(is_hit(target, eff, vel, 0.2, 1.5), [True, False, False])  # slow; far
    root = np.array([[0.0, 0.0], [0.0, 0.0], [-3.0, 0.0]])
    com_vel = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    r = strike_reward(np.array([True, False, False]), root, com_vel, target, eff, vel, 1.375)
    near = 0.2 * math.exp(-2 * 0.01) + 0.8 * min(1.0, 2 / 3 * 1.0)
    far = 0.7 * math.exp(-0.5 * (4.0 - 1.375) ** 2) + 0.3 * math.exp(-0.25)
    np.testing.assert_allclose(r, [1.0, 0.3 * near + 0.3, 0.3 * far])


def test_strike_code_rule_hit_is_the_speed_along_the_approach_not_towards_the_centre():
    # the hand passes 0.15 m beside the target's centre at 2 m/s along the root→target direction
    target, eff, vel = np.array([[1.0, 0.0, 1.0]]), np.array([[0.95, 0.15, 1.0]]), np.array([[2.0, 0.0, 0.0]])
    assert not is_hit(target, eff, vel, 0.2, 1.5)[0]  # towards the centre: 2 · 0.05 / 0.158 = 0.63 m/s
    assert is_hit(target, eff, vel, 0.2, 1.5, root_xy=np.zeros((1, 2)))[0]
    assert not is_hit(target, eff, vel, 0.2, 1.5, root_xy=np.array([[1.0, -3.0]]))[0]  # approach along +y: 0 m/s


def test_strike_code_rule_reward_squares_the_strike_speed_and_pays_nothing_for_moving_away():
    target, root = np.array([[1.0, 0.0, 1.0], [6.0, 0.0, 1.0], [6.0, 0.0, 1.0]]), np.zeros((3, 2))
    eff, vel = np.array([[0.9, 0.0, 1.0]] * 3), np.array([[0.75, 0.0, 0.0]] * 3)
    com = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]])
    no_hit = np.zeros(3, dtype=bool)
    code = strike_reward(no_hit, root, com, target, eff, vel, 1.375, rule="code", hit_speed=1.5)
    paper = strike_reward(no_hit, root, com, target, eff, vel, 1.375)
    near_pos = 0.2 * math.exp(-2 * 0.01)
    assert code[0] == pytest.approx(0.3 * (near_pos + 0.8 * 0.5 ** 2) + 0.3)  # (0.75 / 1.5)² against Eq. 18's 0.5
    assert paper[0] == pytest.approx(0.3 * (near_pos + 0.8 * 0.5) + 0.3)
    far_pos = 0.7 * math.exp(-0.5 * (6.0 - 1.375) ** 2)
    assert code[1] == pytest.approx(0.3 * (far_pos + 0.3 * math.exp(-4 * 0.25)))
    assert code[2] == pytest.approx(0.3 * far_pos) and paper[2] == pytest.approx(0.3 * (far_pos + 0.3 * math.exp(-2.25)))


def test_strike_targets_paper_disc_and_code_near_ahead_or_far():
    rng, n = np.random.default_rng(0), 4000
    root, heading = rng.uniform(-5, 5, (n, 2)), rng.uniform(-np.pi, np.pi, n)
    paper = sample_targets(np.random.default_rng(1), root, heading, "paper", 10.0)
    dist = np.linalg.norm(paper[:, :2] - root, axis=1)
    assert dist.min() >= 1.0 and dist.max() <= 10.0 and np.all((paper[:, 2] >= 0.9) & (paper[:, 2] <= 1.3))
    assert np.median(dist) > 6.5  # uniform over the disc's area: most targets far
    code = sample_targets(np.random.default_rng(1), root, heading, "code", 10.0)
    delta = code[:, :2] - root
    dist = np.linalg.norm(delta, axis=1)
    near = dist <= 1.1
    assert np.mean(near) == pytest.approx(0.6 + 0.4 * 0.5 / 9.4, abs=0.03)  # near ones, and far ones drawn ≤ 1.1 m
    assert dist.min() >= 0.6 and dist.max() <= 10.0 and np.all((code[:, 2] >= 1.2) & (code[:, 2] <= 1.4))
    off = np.angle(np.exp(1j * (np.arctan2(delta[:, 1], delta[:, 0]) - heading)))
    assert np.mean(np.abs(off[near]) <= 0.5) > 0.95  # the near ones ahead of the character
    far = ~near
    assert np.mean(dist[far]) == pytest.approx((1.1 + 10.0) / 2, abs=0.3)  # distance uniform, not area


def test_strike_code_rule_in_the_env_places_near_targets_ahead_in_the_goal_observation(lib):
    env = make(lib, "strike", n=64, strike_rule="code")
    env.reset(seed=0)
    goal = env.task.goal_obs(env)
    ahead = np.linalg.norm(goal[:, :2], axis=1) <= 1.1
    assert 0.4 < ahead.mean() < 0.8 and np.mean(goal[ahead, 0] > 0.5) > 0.9  # heading frame: x forward
    assert np.all((env.task.target[:, 2] >= 1.2) & (env.task.target[:, 2] <= 1.4))


def test_strike_reward_is_one_for_the_rest_of_the_episode_after_a_hit(lib):
    env = make(lib, "strike", n=2)
    env.reset(seed=0)
    task = env.task
    task.hit[0] = True  # as post_step sets it on a hit
    task.target[0] += [50.0, 0.0, 0.0]  # the hand is now far from the target: no new hit possible
    for _ in range(5):
        _, r, te, tr, _ = env.step(np.zeros((2, env.action_dim)))
        assert r[0] == 1.0 and task.hit[0] and task.goal_obs(env)[0, 3] == 1.0
        assert r[1] < 1.0


def test_strike_post_step_detects_a_real_hand_hit(lib, character):
    env = make(lib, "strike", n=1)
    env.reset(seed=0)
    hand = character.body_id("right_hand")
    # swing the whole character forward at 3 m/s: the hand moves at 3 m/s towards a target just ahead
    qvel = np.zeros(character.nv)
    qvel[0] = 3.0
    env.set_state(0, env.qpos[0, : character.nq], qvel)
    env.task.target[0] = env.xpos[0, hand - 1] + np.array([0.1, 0.0, 0.0])
    env.task.post_step(env)
    assert env.task.hit[0]


def test_obstacle_course_and_height_map(lib):
    platforms, bars = generate_course(0)
    assert platforms == generate_course(0)[0] and platforms != generate_course(1)[0]
    env = make(lib, "obstacles", n=2)
    env.reset(seed=0)
    task: ObstaclesTask = env.task
    obs = task.goal_obs(env)
    assert obs.shape == (2, 200)
    # the first samples lie on the start platform (top at 0): ground relative to the root is −root height
    np.testing.assert_allclose(obs[:, 0], -env.qpos[:, 2], atol=1e-9)
    # one sample that falls in a gap sees the pit
    gaps = [(a1, b0) for (_, a1, _), (b0, _, _) in zip(platforms, platforms[1:]) if b0 > a1 + 1e-9]
    x_gap = 0.5 * sum(gaps[0])
    assert task.ground_height(np.array([x_gap]))[0] == -2.0
    assert env.task.goal_dim == 200 and make(lib, "obstacles", n=1, observe_ceiling=False).task.goal_dim == 100


def _rotate_scene(env, yaw, shift):
    """Rotate every character (and nothing else yet) about z by yaw and shift it horizontally."""
    q = rot.about_z(np.full(env.num_envs, yaw))
    c = env.character
    for i in range(env.num_envs):
        qpos = env.qpos[i].copy()
        qvel = env.qvel[i].copy()
        qpos[0:3] = rot.rotate(q[i], qpos[0:3]) + shift
        qpos[3:7] = rot.mul(q[i], qpos[3:7])
        qvel[0:3] = rot.rotate(q[i], qvel[0:3])  # root angular velocity is local: unchanged
        env.set_state(i, qpos[: c.nq], qvel[: c.nv])
    return q


def _turn_points(q, shift, pts):
    return rot.rotate(q, np.concatenate([pts, np.zeros((len(pts), 1))], axis=1))[:, :2] + shift[:2]


@pytest.mark.parametrize("task_name", ["heading", "location", "dribble", "strike"])
def test_goal_observation_is_invariant_to_rotating_the_scene(lib, task_name):
    env = make(lib, task_name, n=3)
    env.reset(seed=4)
    before = env.observe().copy()
    yaw, shift = 1.1, np.array([3.0, -2.0, 0.0])
    t = env.task
    if task_name == "dribble":
        ball = t.ball_pos(env).copy()
    q = _rotate_scene(env, yaw, shift)
    if task_name == "heading":
        t.direction[:] = rot.rotate(q, np.concatenate([t.direction, np.zeros((3, 1))], axis=1))[:, :2]
    elif task_name in ("location", "dribble"):
        t.target[:] = _turn_points(q, shift, t.target)
    elif task_name == "strike":
        t.target[:] = rot.rotate(q, t.target) + shift
    if task_name == "dribble":
        for i, d in enumerate(env.datas):
            d.qpos[t.qadr : t.qadr + 3] = rot.rotate(q[i], ball[i]) + shift
            d.qpos[t.qadr + 3 : t.qadr + 7] = rot.mul(q[i], d.qpos[t.qadr + 3 : t.qadr + 7])
            d.qvel[t.vadr : t.vadr + 3] = rot.rotate(q[i], d.qvel[t.vadr : t.vadr + 3])
        env._read(env._all_ids)
    after = env.observe()
    np.testing.assert_allclose(after, before, atol=2e-5)


@pytest.mark.parametrize("task_name", TASK_NAMES)
def test_each_task_runs_a_thousand_random_steps(lib, task_name):
    env = make(lib, task_name, n=2)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    returns = []
    for _ in range(1000):
        obs, r, te, tr, info = env.step(rng.uniform(-1, 1, (2, env.action_dim)))
        assert obs.shape == (2, env.obs_dim) and np.all(np.isfinite(obs))
        assert np.all((r >= 0) & (r <= 1))
        if "episodes" in info:
            returns += info["episodes"]["normalized_task_return"].tolist()
    assert returns and all(0.0 <= x <= 1.0 for x in returns)
    if task_name == "style":
        assert max(returns) == 0.0


def test_strike_body_must_be_a_character_body(lib):
    from amprl.errors import ConfigError

    with pytest.raises(ConfigError, match="strike_body 'strike_target'"):
        make(lib, "strike", strike_body="strike_target")


@pytest.mark.parametrize("task_name", ["heading", "location"])
def test_goals_are_resampled_after_a_random_number_of_steps_within_the_configured_range(lib, task_name):
    """Goals change at reset and then every resample_steps_min..max control steps (paper: heading
    and location change during an episode), never in between; each env has its own timer."""
    env = make(lib, task_name, n=8, resample_steps_min=5, resample_steps_max=9)
    env.cfg.early_termination = False
    env.reset(seed=0)
    goal = lambda: (env.task.direction.copy() if task_name == "heading" else env.task.target.copy())  # noqa: E731
    last, changes = goal(), [[] for _ in range(env.num_envs)]
    zero = np.zeros((env.num_envs, env.action_dim))
    for t in range(1, 40):
        env.step(zero)
        now = goal()
        for i in np.flatnonzero(np.any(now != last, axis=1)):
            changes[i].append(t)
        last = now
    gaps = [b - a for c in changes for a, b in zip([0, *c], c)]
    assert min(gaps) >= 5 and max(gaps) <= 9, gaps
    assert len({tuple(c) for c in changes}) > 1  # timers differ between envs


def test_every_task_reward_is_one_at_its_optimum_so_a_perfect_episode_normalises_to_one():
    """Table 1's normalisation needs r_G ≤ 1 with 1 reachable: each reward at its best case."""
    x = np.array([[1.0, 0.0]])
    assert heading_reward(x, np.array([2.0]), np.array([[2.0, 0.0, 0.3]]))[0] == pytest.approx(1.0)  # obstacles too
    assert location_reward(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 3)), 1.0)[0] == pytest.approx(1.0)
    assert location_reward(np.array([[0.4, 0.0]]), np.zeros((1, 2)), np.zeros((1, 3)), 1.0)[0] < 1.0  # only at x*
    # character at the ball moving to it at v*, the ball at the target moving on at v*
    r, _ = dribble_reward(np.array([[-0.1, 0.0]]), np.zeros((1, 2)), np.array([[1.0, 0.0, 0.0]]), np.zeros((1, 2)),
                          np.array([[1.0, 0.0, 0.0]]), np.array([[1e-9, 0.0]]))
    assert r[0] == pytest.approx(1.0, abs=1e-9)
    target = np.array([[1.0, 0.0, 1.0]])
    best_unhit = strike_reward(np.array([False]), np.zeros((1, 2)), np.zeros((1, 3)), target, target,
                               np.array([[9.0, 0.0, 0.0]]), 1.375)[0]
    assert best_unhit == pytest.approx(0.6) and strike_reward(
        np.array([True]), np.zeros((1, 2)), np.zeros((1, 3)), target, target, np.zeros((1, 3)), 1.375)[0] == 1.0


@pytest.mark.parametrize("task_name", ["heading", "location", "strike"])
def test_normalised_task_return_is_the_episode_reward_sum_over_the_time_limit(lib, task_name):
    """Falls count against the return (÷ the time limit, not the episode's length); truncated
    episodes that earned r_G every step would score Σ r_G / T."""
    env = CharacterEnv(EnvConfig(num_envs=4, episode_steps=25), TaskConfig(name=task_name), lib, seed=0)
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    running, seen = np.zeros(4), {"fell": 0, "truncated": 0}
    for _ in range(150):
        _, r, te, tr, info = env.step(rng.uniform(-1, 1, (4, env.action_dim)))
        running += r
        if "episodes" in info:
            ep = info["episodes"]
            ids = ep["env_ids"]
            np.testing.assert_allclose(ep["normalized_task_return"], running[ids] / 25, rtol=1e-12)
            assert np.all(ep["normalized_task_return"] <= ep["length"] / 25 + 1e-12)
            seen["fell"] += int(ep["terminated"].sum())
            seen["truncated"] += int((~ep["terminated"]).sum())
            running[ids] = 0.0
    assert seen["fell"] and seen["truncated"], seen


def test_render_markers_show_the_heading_and_the_location_goal(lib):
    """amprl render draws the goals the scene has no object for: heading's arrow along d* with a
    length ∝ v*, location's disc on the ground at x*; drawn into a real MuJoCo scene."""
    import mujoco

    from amprl.render import draw_markers

    env = make(lib, "heading", n=2)
    env.reset(seed=3)
    (arrow,) = env.task.markers(env, 1)
    np.testing.assert_allclose(arrow.mat[:2, 2], env.task.direction[1], atol=1e-12)  # the arrow's axis is d*
    assert arrow.size[2] == pytest.approx(0.4 * env.task.speed[1])
    np.testing.assert_allclose(arrow.mat.T @ arrow.mat, np.eye(3), atol=1e-12)
    loc = make(lib, "location", n=2)
    loc.reset(seed=3)
    (disc,) = loc.task.markers(loc, 0)
    np.testing.assert_allclose(disc.pos[:2], loc.task.target[0])
    from amprl.render import Camera  # the camera frames the character and a far goal together

    assert env.task.focus(env, 0) is None
    cam = Camera().follow(loc.qpos[0, :3], loc.task.focus(loc, 0))
    np.testing.assert_allclose(cam.lookat[:2], 0.5 * (loc.qpos[0, :2] + loc.task.target[0]))
    assert cam.distance >= 1.3 * np.linalg.norm(loc.task.target[0] - loc.qpos[0, :2])
    scene = mujoco.MjvScene(env.model, maxgeom=100)
    mujoco.mjv_updateScene(env.model, env.datas[1], mujoco.MjvOption(), None, mujoco.MjvCamera(),
                           mujoco.mjtCatBit.mjCAT_ALL, scene)
    n = scene.ngeom
    draw_markers(scene, [arrow, disc])
    assert scene.ngeom == n + 2 and scene.geoms[n].type == mujoco.mjtGeom.mjGEOM_ARROW
    np.testing.assert_allclose(scene.geoms[n].size, arrow.size, rtol=1e-6)


def test_a_character_at_rest_scores_nothing_on_heading_obstacles_and_style_and_little_on_location(lib):
    """The still-character baseline of ``amprl eval``: with the code's rule (Eq. 11 as written would pay
    exp(−0.25 v*²)), heading and obstacles pay a character at rest nothing, whatever the drawn speeds; location,
    far from its target and not moving, little; the style task 0."""
    from amprl.eval import still_task_return

    assert still_task_return(make(lib, "heading", n=8, speed_min=1.0, speed_max=1.0), seed=0) == 0.0
    wide = make(lib, "heading", n=32)
    assert still_task_return(wide, seed=0) == 0.0
    assert wide.task.speed.std() > 0.5  # (the goals were drawn: speeds spread over [1, 5])
    assert still_task_return(make(lib, "obstacles", n=2), seed=0) == 0.0
    assert still_task_return(make(lib, "location", n=8), seed=0) < 0.2
    assert still_task_return(make(lib, "style", n=2), seed=0) == 0.0
