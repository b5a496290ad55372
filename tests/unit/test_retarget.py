"""Retargeting is checked against an independent forward kinematics of DeepMimic's own character file."""

import json

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from amprl import rotations as rot
from amprl.motion.io import load_motion
from amprl.motion.retarget import euler_candidates
from tests.conftest import DEEPMIMIC_CLIPS

DM_BODY = {  # DeepMimic joint name -> our body
    "root": "pelvis", "chest": "torso", "neck": "head", "right_hip": "right_thigh", "right_knee": "right_shin",
    "right_ankle": "right_foot", "right_shoulder": "right_upper_arm", "right_elbow": "right_lower_arm",
    "right_wrist": "right_hand", "left_hip": "left_thigh", "left_knee": "left_shin", "left_ankle": "left_foot",
    "left_shoulder": "left_upper_arm", "left_elbow": "left_lower_arm", "left_wrist": "left_hand",
}


def deepmimic_fk(character_file, frame):
    """World joint positions of one DeepMimic frame, straight from the C++ semantics (Y-up)."""
    joints = json.loads(character_file.read_text())["Skeleton"]["Joints"]
    sizes = {"none": 7, "spherical": 4, "revolute": 1, "fixed": 0}
    off = 1
    pos, R = {}, {}
    for j in joints:
        v = frame[off : off + sizes[j["Type"]]]
        off += sizes[j["Type"]]
        if j["Type"] == "none":
            pos[j["ID"]] = np.array(v[:3])
            R[j["ID"]] = Rotation.from_quat(np.array(v[3:7])[[1, 2, 3, 0]])
            continue
        p = j["Parent"]
        attach = np.array([j["AttachX"], j["AttachY"], j["AttachZ"]])
        pos[j["ID"]] = pos[p] + R[p].apply(attach)
        if j["Type"] == "spherical":
            local = Rotation.from_quat(np.array(v)[[1, 2, 3, 0]])
        elif j["Type"] == "revolute":
            local = Rotation.from_rotvec([0.0, 0.0, v[0]])
        else:
            local = Rotation.identity()
        R[j["ID"]] = R[p] * local
    return {j["Name"]: pos[j["ID"]] for j in joints}


@pytest.mark.parametrize("path", DEEPMIMIC_CLIPS, ids=lambda p: p.name)
def test_retargeted_clip_reproduces_deepmimic_forward_kinematics(path, fixtures, character):
    frames = json.loads(path.read_text())["Frames"]
    motion = load_motion(path, character)
    m, d = character.model, mujoco.MjData(character.model)
    worst = 0.0
    for t, frame in enumerate(frames):
        dm = deepmimic_fk(fixtures / "deepmimic/characters/humanoid3d.txt", frame)
        d.qpos[:] = motion.qpos[t]
        mujoco.mj_kinematics(m, d)
        for name, p in dm.items():
            ours = d.xpos[m.body(DM_BODY[name]).id]
            worst = max(worst, np.abs(ours - np.array([p[0], -p[2], p[1]])).max())
    assert worst < 1e-9


def test_every_euler_candidate_is_the_same_rotation():
    rng = np.random.default_rng(1)
    q = rot.normalize(rng.normal(size=(50, 4)))
    cands = euler_candidates(q)
    assert cands.shape == (50, 54, 3)
    target = rot.to_matrix(q)
    for k in range(cands.shape[1]):
        np.testing.assert_allclose(rot.euler_xyz_to_matrix(cands[:, k]), target, atol=1e-12)


def test_branch_choice_keeps_clips_inside_limits_where_possible(fixtures, character):
    """walk fits the joint ranges entirely; run/jog break hip_x by at most ~4° (fixtures README §4.4)."""
    for clip, worst in (("walk", 0.0), ("jog", 1.8), ("run", 4.2)):
        m = load_motion(fixtures / f"deepmimic/motions/humanoid3d_{clip}.txt", character)
        q = m.qpos[:, 7:]
        over = np.maximum(character.dof_low - q, 0) + np.maximum(q - character.dof_high, 0)
        assert np.degrees(over.max()) <= worst + 1e-9, clip


def test_branch_choice_beats_the_principal_branch_on_acrobatics(fixtures, character):
    from amprl.motion.deepmimic import load_deepmimic

    raw = load_deepmimic(fixtures / "deepmimic/motions/humanoid3d_spinkick.txt")
    chosen = load_motion(fixtures / "deepmimic/motions/humanoid3d_spinkick.txt", character).qpos[:, 7:]

    def violation(q):
        return np.degrees(np.maximum(character.dof_low - q, 0) + np.maximum(q - character.dof_high, 0)).sum()

    principal = chosen.copy()
    for g in character.joints:
        if g.spherical:
            e = Rotation.from_quat(raw.local_quat[g.body][:, [1, 2, 3, 0]]).as_euler("XYZ")
            principal[:, list(g.dofs)] = e
    assert violation(chosen) < 0.8 * violation(principal)


def test_backflip_deepmimic_and_poselib_give_the_same_trajectory(fixtures, character):
    """Cross-format parity: the two files are the same motion (.npy rounded to 5 decimals)."""
    a = load_motion(fixtures / "deepmimic/motions/humanoid3d_backflip.txt", character)
    b = load_motion(fixtures / "amp_humanoid/motions/amp_humanoid_backflip.npy", character)
    np.testing.assert_allclose(a.times, b.times, atol=1e-9)
    assert np.abs(a.qpos[:, :3] - b.qpos[:, :3]).max() <= 1e-4  # root position, m
    assert np.abs(np.abs(np.sum(a.qpos[:, 3:7] * b.qpos[:, 3:7], -1)) - 1).max() < 1e-8  # root rotation
    # Every joint rotation, as a rotation: geodesic angle <= 1e-4 rad.
    for g in character.joints:
        ia = list(7 + np.array(g.dofs))
        if g.spherical:
            ra, rb = rot.euler_xyz_to_matrix(a.qpos[:, ia]), rot.euler_xyz_to_matrix(b.qpos[:, ia])
            cosang = (np.einsum("tij,tij->t", ra, rb) - 1) / 2
            assert np.arccos(np.clip(cosang, -1, 1)).max() <= 1e-4, g.name
        else:
            assert np.abs(a.qpos[:, ia] - b.qpos[:, ia]).max() <= 1e-4, g.name
    # The hinge angles themselves agree to 1e-4 rad except near gimbal lock (|cos y-angle| < 0.1),
    # where x and z are ill-conditioned and the .npy's 5-decimal rounding is amplified by 1/cos.
    for g in character.joints:
        if not g.spherical:
            continue
        ia = list(7 + np.array(g.dofs))
        ok = np.abs(np.cos(a.qpos[:, ia[1]])) >= 0.1
        assert np.abs(a.qpos[ok][:, ia] - b.qpos[ok][:, ia]).max() <= 1e-4, g.name
    # Body positions by forward kinematics: <= 1e-4 m.
    xa, _ = character.forward_kinematics(a.qpos[:, :3], a.qpos[:, 3:7], a.qpos[:, 7:])
    xb, _ = character.forward_kinematics(b.qpos[:, :3], b.qpos[:, 3:7], b.qpos[:, 7:])
    assert np.abs(xa - xb).max() <= 1e-4
