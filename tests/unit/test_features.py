"""Φ: layout, kinematic replay parity (simulator vs motion library) and heading invariance."""

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amprl import rotations as rot
from amprl.features import amp_feature_dim, amp_features
from amprl.motion import quality
from amprl.motion.io import load_motion
from amprl.motion.motion import Motion, compute_qvel
from amprl.motion.synth import synth_walk
from amprl.state import state_from_mjdata, state_from_qpos_qvel
from tests.conftest import HUMANOID_CLIPS


def test_dimension_and_layout(character):
    assert amp_feature_dim(character) == 105
    qpos = character.neutral_qpos()
    qpos[7 + character.dof_names.index("right_knee")] = 0.5
    qvel = np.zeros(character.nv)
    qvel[0] = 1.0  # walking forward at 1 m/s
    qvel[6 + 3] = 2.0  # neck_x rate
    phi = amp_features(character, state_from_qpos_qvel(character, qpos[None], qvel[None]))[0]
    assert phi.shape == (105,)
    assert phi[0] == pytest.approx(qpos[2])  # root height
    np.testing.assert_allclose(phi[1:7], [1, 0, 0, 0, 0, 1], atol=1e-7)  # upright, heading removed
    np.testing.assert_allclose(phi[7:10], [1, 0, 0], atol=1e-7)
    assert phi[61 + 2] == pytest.approx(0.5)  # hinges: right_elbow, left_elbow, right_knee, left_knee
    assert phi[65 + 3] == pytest.approx(2.0)
    rf = phi[93 + 6 : 93 + 9]  # right foot relative to root, heading frame
    assert rf[1] < 0 and rf[2] < -0.7  # right side is -y, below the pelvis


def test_heading_frame_turns_world_velocity_into_forward(character):
    qpos = character.neutral_qpos()
    qpos[3:7] = rot.about_z(np.pi / 2)  # facing +y
    qvel = np.zeros(character.nv)
    qvel[1] = 2.0  # moving along +y
    phi = amp_features(character, state_from_qpos_qvel(character, qpos[None], qvel[None]))[0]
    np.testing.assert_allclose(phi[7:10], [2, 0, 0], atol=1e-6)


@pytest.mark.parametrize("path", HUMANOID_CLIPS, ids=lambda p: p.name)
def test_kinematic_replay_parity_on_every_frame(path, character):
    """Pose+velocity into MjData, mj_forward, Φ from the simulator == Φ from the library (1e-5)."""
    m = load_motion(path, character)
    assert quality.replay_feature_error(character, m) <= 1e-5


def test_replay_parity_uses_the_simulators_bodies_not_ours(character):
    """Guard: the simulator side really reads MjData.xpos (a corrupted xpos must show up)."""
    m = synth_walk(character=character)
    qpos, qvel = m.qpos_qvel_at(m.times[:3])
    datas = []
    for q, v in zip(qpos, qvel):
        d = mujoco.MjData(character.model)
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(character.model, d)
        d.xpos[character.key_body_ids[0], 0] += 0.01
        datas.append(d)
    phi_sim = amp_features(character, state_from_mjdata(character, datas))
    phi_lib = amp_features(character, m.state_at(character, m.times[:3]))
    assert np.abs(phi_sim - phi_lib).max() == pytest.approx(0.01, abs=1e-5)


def _transformed(m: Motion, yaw: float, dx: float, dy: float) -> Motion:
    qpos = m.qpos.copy()
    q = rot.about_z(np.full(len(qpos), yaw))
    qpos[:, 0:3] = rot.rotate(q, qpos[:, 0:3]) + np.array([dx, dy, 0.0])
    qpos[:, 3:7] = rot.mul(q, qpos[:, 3:7])
    return Motion(m.name, m.times, qpos, compute_qvel(m.times, qpos), m.loop, m.source, m.character)


@pytest.fixture(scope="module")
def spinkick(fixtures, character):
    return load_motion(fixtures / "deepmimic/motions/humanoid3d_spinkick.txt", character)


@settings(max_examples=25, deadline=None)
@given(
    yaw=st.floats(-np.pi, np.pi, allow_nan=False),
    dx=st.floats(-100, 100, allow_nan=False),
    dy=st.floats(-100, 100, allow_nan=False),
)
def test_phi_is_invariant_to_vertical_rotation_and_horizontal_shift(spinkick, character, yaw, dx, dy):
    moved = _transformed(spinkick, yaw, dx, dy)
    t = np.linspace(0, 3 * spinkick.length, 97)  # across cycle boundaries too
    a = amp_features(character, spinkick.state_at(character, t))
    b = amp_features(character, moved.state_at(character, t))
    scale = np.maximum(1.0, np.abs(a))
    assert (np.abs(a - b) / scale).max() < 2e-5


def test_world_root_phi_turns_only_the_roots_rotation_and_velocities_with_the_character(spinkick, character):
    """``env.world_root`` (the authors' single-clip Φ): turning the clip about z changes slots 1-12 — the root's
    rotation and velocities, now world vectors that turn with it — and nothing else; with the heading frame
    (the default) nothing changes."""
    yaw = 0.7
    moved = _transformed(spinkick, yaw, 3.0, -2.0)
    t = np.linspace(0, 2 * spinkick.length, 41)
    a = amp_features(character, spinkick.state_at(character, t), world_root=True)
    b = amp_features(character, moved.state_at(character, t), world_root=True)
    local = amp_features(character, spinkick.state_at(character, t))
    root = slice(1, 13)
    rest = np.r_[0, 13 : a.shape[1]]
    np.testing.assert_allclose(a[:, rest], b[:, rest], atol=2e-5)
    np.testing.assert_allclose(a[:, rest], local[:, rest], atol=1e-6)  # (outside the root slots: the same Φ)
    q = rot.about_z(np.full(len(t), yaw))
    for lo in (1, 4, 7, 10):  # the rotation's two axes, the linear and the angular velocity: each turned by yaw
        np.testing.assert_allclose(rot.rotate(q, a[:, lo : lo + 3].astype(np.float64)), b[:, lo : lo + 3], atol=2e-5)
    assert np.abs(a[:, root] - b[:, root]).max() > 0.1  # (the slots do depend on the heading)


def test_world_root_phi_of_a_character_facing_plus_y_says_so(character):
    qpos = character.neutral_qpos()
    qpos[3:7] = rot.about_z(np.pi / 2)  # facing +y
    qvel = np.zeros(character.nv)
    qvel[1] = 2.0  # moving along +y
    phi = amp_features(character, state_from_qpos_qvel(character, qpos[None], qvel[None]), world_root=True)[0]
    np.testing.assert_allclose(phi[1:4], [0, 1, 0], atol=1e-6)  # its x axis points along +y
    np.testing.assert_allclose(phi[7:10], [0, 2, 0], atol=1e-6)  # and it moves along +y, in world axes
