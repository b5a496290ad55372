"""The numpy rotations (`amprl.rotations`, the host env) and their torch twins (`amprl.env.device_features`, the
Warp device loop) agree on random inputs, hard cases included: Euler angles at ±90°, antipodal and identical
slerp ends, a body pointing straight up (no heading); and so do what is built on them, Φ, the policy's
observation and the heading reward, on random states through the simulator. Each twin is also held to a
property of its own, so that two equal mistakes do not pass."""

import math

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import amprl.env.device_features as tw
from amprl import rotations as rot

finite = st.floats(-1.0, 1.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
near_pole = st.sampled_from([math.pi / 2, -math.pi / 2]).flatmap(lambda p: st.floats(p - 1e-6, p + 1e-6))


@st.composite
def quats(draw, n=8):
    q = np.array([[draw(finite) for _ in range(4)] for _ in range(n)])
    q[np.linalg.norm(q, axis=1) < 1e-3] = [1.0, 0, 0, 0]
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@st.composite
def vectors(draw, n=8):
    return np.array([[draw(st.floats(-10, 10, allow_nan=False)) for _ in range(3)] for _ in range(n)])


def t(x):
    return torch.as_tensor(x, dtype=torch.float64)


CLOSE = dict(atol=1e-10, rtol=1e-9)


@settings(max_examples=60, deadline=None)
@given(q=quats(), v=vectors())
def test_rotate_and_the_matrix_agree_and_preserve_lengths(q, v):
    np.testing.assert_allclose(tw.rotate(t(q), t(v)).numpy(), rot.rotate(q, v), **CLOSE)
    m = tw.quat_matrix(t(q)).numpy()
    np.testing.assert_allclose(m, rot.to_matrix(q), **CLOSE)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", m, v), rot.rotate(q, v), **CLOSE)  # the matrix is the rotation
    np.testing.assert_allclose(np.linalg.norm(rot.rotate(q, v), axis=1), np.linalg.norm(v, axis=1), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(a=st.lists(st.tuples(angle, st.one_of(angle, near_pole), angle), min_size=8, max_size=8))
def test_euler_xyz_matrices_agree_also_at_gimbal_lock(a):
    a = np.array(a)
    m = rot.euler_xyz_to_matrix(a)
    np.testing.assert_allclose(tw.euler_xyz_matrix(t(a)).numpy(), m, **CLOSE)
    x, y, z = (rot.axis_angle_to_matrix(np.eye(3)[i], a[:, i]) for i in range(3))
    np.testing.assert_allclose(m, x @ y @ z, atol=1e-12)  # R = Rx·Ry·Rz, MuJoCo's three hinges


@settings(max_examples=60, deadline=None)
@given(q=quats(), th=st.lists(angle, min_size=8, max_size=8))
def test_axis_angle_matrices_agree(q, th):
    axis = q[:, 1:] / np.maximum(np.linalg.norm(q[:, 1:], axis=1, keepdims=True), 1e-9)
    axis[np.linalg.norm(q[:, 1:], axis=1) < 1e-6] = [0, 0, 1]
    th = np.array(th)
    np.testing.assert_allclose(tw.axis_angle_matrix(t(axis), t(th)).numpy(), rot.axis_angle_to_matrix(axis, th), **CLOSE)
    np.testing.assert_allclose(rot.axis_angle_to_matrix(axis, th), rot.to_matrix(rot.from_axis_angle(axis, th)), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(q=quats(), v=vectors())
def test_heading_and_the_heading_frame_agree(q, v):
    c, s = rot.heading_cos_sin(q)
    ct, st_ = tw.heading_cos_sin(t(q))
    np.testing.assert_allclose(ct.numpy(), c, **CLOSE)
    np.testing.assert_allclose(st_.numpy(), s, **CLOSE)
    np.testing.assert_allclose(tw.unyaw(ct, st_, t(v)).numpy(), rot.unyaw(c, s, v), **CLOSE)
    np.testing.assert_allclose(tw.quat_tan_norm_unyaw(t(q), ct, st_).numpy(), rot.quat_tan_norm_unyaw(q, c, s), **CLOSE)
    np.testing.assert_allclose(c * c + s * s, 1.0, atol=1e-12)
    yaw = np.arctan2(s, c)  # the heading frame of a pure yaw by that angle is the identity
    np.testing.assert_allclose(rot.quat_tan_norm_unyaw(rot.about_z(yaw), c, s), [[1, 0, 0, 0, 0, 1]] * len(q), atol=1e-9)


def test_a_body_pointing_straight_up_or_down_has_heading_zero_in_both():
    up = rot.from_axis_angle(np.array([[0.0, 1, 0], [0, 1, 0], [0, 1, 0]]), np.array([-math.pi / 2, math.pi / 2, -math.pi / 2]))
    up = rot.mul(rot.about_z(np.array([0.0, 0.0, 1.3])), up)  # a yaw on top changes nothing: still no heading
    c, s = rot.heading_cos_sin(up)
    ct, st_ = tw.heading_cos_sin(t(up))
    assert np.allclose(c, 1) and np.allclose(s, 0) and np.allclose(ct.numpy(), 1) and np.allclose(st_.numpy(), 0)
    # in float32 (the device loop's) too, where the upright axis projects to ~1e-7, not 0 (a heading of 0 or π by
    # rounding's sign: found by the Φ twin test on the root quaternion (0, 1/√2, 0, 1/√2))
    for q in (up, np.array([[0.0, 2**-0.5, 0.0, 2**-0.5]])):
        q32 = torch.as_tensor(q, dtype=torch.float32)
        for q32 in (q32, q32 / torch.linalg.vector_norm(q32, dim=-1, keepdim=True)):  # (as Φ's twin normalises it)
            ct, st_ = tw.heading_cos_sin(q32)
            assert np.allclose(ct.numpy(), 1) and np.allclose(st_.numpy(), 0), (q32, ct, st_)


@settings(max_examples=60, deadline=None)
@given(a=quats(), b=quats(), w=st.lists(st.floats(0, 1), min_size=8, max_size=8))
def test_slerp_agrees_and_stays_on_the_shortest_arc(a, b, w):
    w = np.array(w)
    got = rot.slerp(a, b, w)
    np.testing.assert_allclose(tw.slerp(t(a), t(b), t(w)).numpy(), got, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-12)
    # the angle from a is w times the angle between a and b (as rotations: the shorter way round)
    full = 2 * np.arccos(np.clip(np.abs(np.sum(a * b, axis=1)), 0, 1))
    part = 2 * np.arccos(np.clip(np.abs(np.sum(a * got, axis=1)), 0, 1))
    np.testing.assert_allclose(part, w * full, atol=2e-6)


def test_slerp_between_identical_and_antipodal_ends_is_that_rotation():
    a = rot.normalize(np.array([[0.3, -0.2, 0.9, 0.1], [0.5, 0.5, -0.5, 0.5]]))
    for b in (a, -a):  # -q is the same rotation: no arc at all
        for w in (0.0, 0.3, 1.0):
            got = rot.slerp(a, b, np.full(2, w))
            dev = tw.slerp(t(a), t(b), t(np.full(2, w))).numpy()
            np.testing.assert_allclose(rot.to_matrix(got), rot.to_matrix(a), atol=1e-9)
            np.testing.assert_allclose(rot.to_matrix(dev), rot.to_matrix(a), atol=1e-9)


# ---------------------------------------------------------------- Φ, observations and rewards on random states
_ENV = {}


def _env():
    if not _ENV:
        from amprl.builder import build_env
        from amprl.config import Config

        env = build_env(Config.load(overrides=["env.num_envs=1"]), seed=0)
        _ENV["env"], _ENV["f"] = env, tw.DeviceFeatures(env, torch.device("cpu"))
    return _ENV["env"], _ENV["f"]


@st.composite
def states(draw, n=4):
    """Random humanoid states: any root orientation, joint angles anywhere in ±π (some at an Euler pole), velocities."""
    env, _ = _env()
    c = env.character
    q = draw(quats(n))
    dof = np.array([[draw(st.one_of(angle, near_pole)) for _ in range(c.num_dof)] for _ in range(n)])
    qpos = np.concatenate([draw(vectors(n)) * 0.1 + [0, 0, 1], q, dof], axis=1)
    qvel = np.array([[draw(st.floats(-8, 8, allow_nan=False)) for _ in range(c.nv)] for _ in range(n)])
    return qpos, qvel


def _simulated(qpos, qvel):
    import mujoco

    env, _ = _env()
    d = mujoco.MjData(env.model)
    out = []
    for p, v in zip(qpos, qvel):
        d.qpos[:], d.qvel[:] = p, v
        mujoco.mj_forward(env.model, d)
        out.append((d.xpos.copy(), d.xquat.copy(), d.cvel.copy()))
    return [np.stack(x) for x in zip(*out)]


@settings(max_examples=25, deadline=None)
@given(s=states(), world_root=st.booleans())
def test_phi_and_the_policy_observation_agree_with_their_device_twins_on_random_states(s, world_root):
    """On the simulator's own arrays (mj_forward of random states), to float32 precision (the device's), in the
    heading frame and with ``env.world_root``."""
    from amprl.env.observations import policy_body_obs
    from amprl.features import amp_features
    from amprl.state import kinematic_state

    env, f = _env()
    qpos, qvel = s
    xpos, xquat, cvel = _simulated(qpos, qvel)
    c = env.character
    phi = amp_features(c, kinematic_state(c, qpos, qvel, xpos[:, c.key_body_ids]), world_root)
    f32 = lambda x: torch.as_tensor(x, dtype=torch.float32)  # noqa: E731  (the device loop runs in float32)
    f.world_root = world_root
    try:
        np.testing.assert_allclose(f.amp_features(f32(qpos), f32(qvel), f32(xpos)).numpy(), phi, atol=2e-4, rtol=1e-4)
        body = xpos[:, 1:], xquat[:, 1:], cvel[:, 1:]
        com = np.einsum("nbi,b->ni", body[0] + rot.rotate(body[1], env._body_ipos), env._body_mass) / env._body_mass.sum()
        obs = policy_body_obs(*body, com, world_root)
        np.testing.assert_allclose(f.body_obs(f32(xpos), f32(xquat), f32(cvel)).numpy(), obs, atol=2e-4, rtol=1e-4)
    finally:
        f.world_root = False
    assert np.isfinite(phi).all() and abs(obs[:, 0] - qpos[:, 2]).max() < 1e-6  # (its first slot: the root height, float32)


@settings(max_examples=60, deadline=None)
@given(d=vectors(), v=st.lists(st.floats(0, 5), min_size=8, max_size=8), com=vectors())
def test_the_heading_reward_agrees_with_its_device_twin_and_pays_nothing_unless_advancing(d, v, com):
    from amprl.tasks.heading import heading_reward

    d = d[:, :2]
    d[np.linalg.norm(d, axis=1) < 1e-6] = [1.0, 0.0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    v = np.array(v)
    for rule in (False, True):
        host = heading_reward(d, v, com, zero_unless_advancing=rule)
        np.testing.assert_allclose(tw.heading_reward(t(d), t(v), t(com), rule).numpy(), host, **CLOSE)
    along = np.einsum("ni,ni->n", d, com[:, :2])
    assert (heading_reward(d, v, com, zero_unless_advancing=True)[along <= 0] == 0).all()
    assert np.all((0 <= host) & (host <= 1))
