import json

import mujoco
import numpy as np
import pytest

from amprl import rotations as rot
from amprl.character import load_character
from amprl.errors import CharacterError


def test_mjcf_loads_with_plain_from_xml_path(character):
    m = mujoco.MjModel.from_xml_path(str(character.xml_path))
    assert (m.nq, m.nv, m.nu) == (35, 34, 28)
    assert m.nbody == 16  # world + 15
    assert sum(m.body_mass) == pytest.approx(45.0)  # DeepMimic humanoid3d total


def test_body_offsets_match_deepmimic_character_file(character, fixtures):
    """Each DeepMimic joint attach point, rotated Y-up → Z-up, is our body's pos."""
    doc = json.loads((fixtures / "deepmimic/characters/humanoid3d.txt").read_text())
    dm_to_ours = {
        "chest": "torso", "neck": "head", "right_hip": "right_thigh", "right_knee": "right_shin",
        "right_ankle": "right_foot", "right_shoulder": "right_upper_arm", "right_elbow": "right_lower_arm",
        "right_wrist": "right_hand", "left_hip": "left_thigh", "left_knee": "left_shin", "left_ankle": "left_foot",
        "left_shoulder": "left_upper_arm", "left_elbow": "left_lower_arm", "left_wrist": "left_hand",
    }
    masses = {b["Name"]: b["Mass"] for b in doc["BodyDefs"]}
    for j in doc["Skeleton"]["Joints"][1:]:
        body = character.model.body(dm_to_ours[j["Name"]])
        x, y, z = j["AttachX"], j["AttachY"], j["AttachZ"]
        np.testing.assert_allclose(body.pos, [x, -z, y], atol=1e-9)
        assert body.mass[0] == pytest.approx(masses[j["Name"]])


def test_dof_layout_key_and_contact_bodies(character):
    assert character.num_dof == 28
    assert [g.name for g in character.joints] == [
        "abdomen", "neck", "right_shoulder", "right_elbow", "left_shoulder", "left_elbow",
        "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle",
    ]
    assert character.spherical_dofs.shape == (8, 3)
    assert [character.dof_names[i] for i in character.hinge_dofs] == ["right_elbow", "left_elbow", "right_knee", "left_knee"]
    names = [character.model.body(i).name for i in character.key_body_ids]
    assert names == ["right_hand", "left_hand", "right_foot", "left_foot"]
    assert [character.model.body(i).name for i in character.contact_body_ids] == ["right_foot", "left_foot"]


def test_pd_gains_and_torque_limits_are_deepmimics(character):
    by = dict(zip(character.dof_names, zip(character.kp, character.kd, character.torque_limit)))
    assert by["abdomen_y"] == (1000, 100, 200)
    assert by["neck_z"] == (100, 10, 50)
    assert by["right_hip_x"] == (500, 50, 200)
    assert by["left_knee"] == (500, 50, 150)
    assert by["right_ankle_y"] == (400, 40, 90)
    assert by["left_shoulder_x"] == (400, 40, 100)
    assert by["right_elbow"] == (300, 30, 60)


def test_forward_kinematics_equals_mujoco(character):
    rng = np.random.default_rng(0)
    m = character.model
    d = mujoco.MjData(m)
    qpos = np.zeros((20, m.nq))
    qpos[:, :3] = rng.normal(size=(20, 3))
    qpos[:, 3:7] = rot.normalize(rng.normal(size=(20, 4)))
    qpos[:, 7:] = rng.uniform(-3, 3, size=(20, character.num_dof))
    xpos, xmat = character.forward_kinematics(qpos[:, :3], qpos[:, 3:7], qpos[:, 7:])
    for t in range(20):
        d.qpos[:] = qpos[t]
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(xpos[t], d.xpos, atol=1e-12)
        np.testing.assert_allclose(xmat[t].reshape(-1, 9), d.xmat, atol=1e-12)


ROTATED_TREE = """<mujoco><worldbody><body name="root"><freejoint/><geom size="0.1"/>
  <body name="ball" pos="0.1 0.2 0.3" quat="0.9 0.1 -0.3 0.2">
    <joint name="bx" axis="1 0 0"/><joint name="by" axis="0 1 0"/><joint name="bz" axis="0 0 1"/><geom size="0.1"/>
    <body name="knee" pos="0 -0.4 0.1" quat="0.5 0.5 0.5 -0.5"><joint name="k" axis="0 0.6 0.8"/><geom size="0.1"/>
      <body name="fixed" pos="0.2 0 0" quat="0.7 0 0.7 0.1"><geom size="0.1"/></body></body></body>
</body></worldbody></mujoco>"""


def test_forward_kinematics_of_rotated_attach_frames_a_tilted_hinge_and_a_fixed_body_equals_mujoco():
    """The tree solver's paths the humanoid and the dog do not take (their bodies' frames are all identity)."""
    from amprl.character.kinematics import KinematicTree

    m = mujoco.MjModel.from_xml_string(ROTATED_TREE)
    tree = KinematicTree.from_model(m, np.array([[0, 1, 2]]), np.array([3]))
    rng = np.random.default_rng(1)
    qpos = np.concatenate([rng.normal(size=(7, 3)), rot.normalize(rng.normal(size=(7, 4))),
                           rng.uniform(-3, 3, size=(7, 4))], axis=1)
    xpos, xmat = tree.solve(qpos[:, :3], qpos[:, 3:7], qpos[:, 7:])
    d = mujoco.MjData(m)
    for t in range(7):
        d.qpos[:] = qpos[t]
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(xpos[..., t], d.xpos, atol=1e-12)
        np.testing.assert_allclose(xmat[..., t].reshape(-1, 9), d.xmat, atol=1e-12)


def test_stands_still_for_2s_held_by_pd_targets(character):
    m = character.model
    d = mujoco.MjData(m)
    d.qpos[:] = character.neutral_qpos()
    d.ctrl[:] = 0.0  # PD targets = the neutral pose
    mujoco.mj_forward(m, d)
    start = d.qpos.copy()
    steps = int(round(2.0 / m.opt.timestep))
    for _ in range(steps):
        mujoco.mj_step(m, d)
        assert np.all(np.isfinite(d.qpos))
    assert abs(d.qpos[2] - start[2]) < 0.02
    assert np.linalg.norm(d.qpos[:2] - start[:2]) < 0.05
    up = rot.rotate(d.qpos[3:7], np.array([0.0, 0.0, 1.0]))
    assert np.degrees(np.arccos(up[2])) < 3.0
    assert np.abs(d.qpos[7:] - start[7:]).max() < np.radians(2)
    assert np.abs(d.qvel).max() < 0.05


def test_torque_limits_are_respected(character):
    m = character.model
    d = mujoco.MjData(m)
    d.qpos[:] = character.neutral_qpos()
    d.ctrl[:] = character.dof_high[character.actuator_dof]  # far targets: saturate every actuator
    for _ in range(5):
        mujoco.mj_step(m, d)
        limit = character.torque_limit[character.actuator_dof]
        assert np.all(np.abs(d.actuator_force) <= limit + 1e-9)
    assert np.isclose(np.abs(d.actuator_force), character.torque_limit[character.actuator_dof]).any()


def test_unknown_character_is_a_clear_error():
    with pytest.raises(CharacterError, match="unknown character 'dog'"):
        load_character("dog")
