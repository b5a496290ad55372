"""The MJCF and the mapping of a DeepMimic character (:mod:`amprl.character.deepmimic_file` has the
conventions), a motion frame as the model's ``qpos``, and DeepMimic's own forward kinematics to check both."""

from __future__ import annotations

import json
import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from amprl import rotations as rot
from amprl.character.deepmimic_file import (C, ROOT_SIZE, DMCharacter, DMJoint, euler_matrix, matrix_quat, quat_matrix,
                                            xyz_euler)

MAPPING_FORMAT = "amprl-deepmimic-mapping"
UNLIMITED_CTRL = np.pi  # actuator range of an unlimited hinge (amprl normalises actions over it)


def _f(v) -> str:
    return " ".join(f"{x:.6g}" for x in np.atleast_1d(v))


def hinges(j: DMJoint) -> list[tuple[str, np.ndarray, tuple[float, float] | None, int]]:
    """(hinge name, axis in the MuJoCo body frame, range or None, sign) of each hinge of ``j``; the hinge's angle
    is ``sign`` × the DeepMimic angle (revolute) or an x-y-z Euler angle of the converted quaternion."""
    def rng(lo, hi, flip=False):
        if lo > hi:
            return None
        return (-hi, -lo) if flip else (lo, hi)

    if j.type == "spherical":  # MuJoCo x ← DeepMimic x, y ← −z, z ← y
        lo, hi = j.low, j.high
        return [(f"{j.name}_x", np.array([1.0, 0, 0]), rng(lo[0], hi[0]), 1),
                (f"{j.name}_y", np.array([0, 1.0, 0]), rng(lo[2], hi[2], flip=True), 1),
                (f"{j.name}_z", np.array([0, 0, 1.0]), rng(lo[1], hi[1]), 1)]
    if j.type == "revolute":  # DeepMimic's local +z is MuJoCo's −y: a hinge about +y, the angle negated
        return [(j.name, np.array([0, 1.0, 0]), rng(j.low[0], j.high[0], flip=True), -1)]
    return []


def _geom(char: DMCharacter, k: int) -> str:
    b = char.bodies[k]
    frame = C @ euler_matrix(b.attach_theta)  # geom-local (DeepMimic body axes) → MuJoCo body frame
    pos = C @ b.attach
    common = f'name={quoteattr(b.name)} mass="{b.mass:.6g}" rgba="{_f(b.rgba)}"'
    if b.shape == "sphere":
        return f'<geom {common} type="sphere" size="{b.params[0] / 2:.6g}" pos="{_f(pos)}"/>'
    if b.shape == "capsule":  # along the body's y axis: diameter Param0, cylinder length Param1
        half = frame @ np.array([0.0, b.params[1] / 2, 0.0])
        return (f'<geom {common} type="capsule" size="{b.params[0] / 2:.6g}" '
                f'fromto="{_f(pos - half)} {_f(pos + half)}"/>')
    return (f'<geom {common} type="box" size="{_f(b.params / 2)}" pos="{_f(pos)}" '
            f'quat="{_f(matrix_quat(frame))}"/>')


def _body(char: DMCharacter, j: DMJoint, depth: int, out: list[str]) -> None:
    pad = "  " * depth
    if j.parent < 0:
        out.append(f'{pad}<body name={quoteattr(j.name)} pos="0 0 1">')
        out.append(f'{pad}  <freejoint name="root"/>')
        out.append(f'{pad}  <camera name="track" mode="trackcom" pos="0 -4 1.2" xyaxes="1 0 0 0 0.3 1"/>')
    else:
        rot = C @ euler_matrix(j.attach_theta) @ C.T
        quat = "" if np.allclose(rot, np.eye(3)) else f' quat="{_f(matrix_quat(rot))}"'
        out.append(f'{pad}<body name={quoteattr(j.name)} pos="{_f(C @ j.attach)}"{quat}>')
    for name, axis, r, _ in hinges(j):
        limit = f' range="{_f(r)}"' if r is not None else ' limited="false"'
        out.append(f'{pad}  <joint name={quoteattr(name)} axis="{_f(axis)}"{limit}/>')
    out.append(f"{pad}  {_geom(char, j.id)}")
    for child in char.children(j.id):
        _body(char, child, depth + 1, out)
    out.append(f"{pad}</body>")


def dfs_order(char: DMCharacter) -> list[DMJoint]:
    """The joints in the order MuJoCo numbers the bodies: depth first, children in file order."""
    out, stack = [], [char.joints[0]]
    while stack:
        j = stack.pop()
        out.append(j)
        stack.extend(reversed(char.children(j.id)))
    return out


def to_mjcf(char: DMCharacter, name: str) -> str:
    """The character as an MJCF (a floor, the body tree, one position actuator per hinge)."""
    bodies: list[str] = []
    _body(char, char.joints[0], 2, bodies)
    acts = []
    for j in dfs_order(char):  # (MuJoCo numbers joints depth-first: actuator i drives DoF i)
        kp, kd = char.gains.get(j.name, (0.0, 0.0))
        for hname, _, r, _ in hinges(j):
            lo, hi = r if r is not None else (-UNLIMITED_CTRL, UNLIMITED_CTRL)
            force = f' forcelimited="true" forcerange="{-j.torque_lim:.6g} {j.torque_lim:.6g}"' if j.torque_lim > 0 else ""
            acts.append(f'    <position name={quoteattr(hname)} joint={quoteattr(hname)} kp="{kp:.6g}" kv="{kd:.6g}" '
                        f'ctrlrange="{lo:.6g} {hi:.6g}"{force}/>')
    return "\n".join([
        f"<!-- {name}: converted by `amprl characters convert` from {Path(char.source).name} (DeepMimic character file). "
        "Axes: DeepMimic (x, y, z) -> MuJoCo (x, -z, y); spherical joints are x, y, z hinges; revolute joints a "
        "hinge about +y with the angle negated. -->",
        f'<mujoco model={quoteattr(name)}>',
        '  <compiler angle="radian" autolimits="true"/>',
        '  <option timestep="0.004166666666666667" integrator="implicitfast"/>',
        '  <default>',
        '    <joint type="hinge" damping="0" stiffness="0" armature="0.02"/>',
        '    <geom contype="1" conaffinity="0" condim="3" friction="1.0 0.05 0.05"/>',
        '  </default>',
        '  <visual><headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>'
        '<global offwidth="1280" offheight="720"/></visual>',
        '  <asset>',
        '    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.38" rgb2="0.22 0.24 0.28" '
        'width="512" height="512"/>',
        '    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.1"/>',
        '  </asset>',
        '  <worldbody>',
        '    <light name="sun" pos="0 0 5" dir="0 0 -1" directional="true"/>',
        '    <geom name="floor" type="plane" size="0 0 1" material="grid" contype="0" conaffinity="1"/>',
        *bodies,
        '  </worldbody>',
        '  <actuator>', *acts, '  </actuator>',
        '</mujoco>', ""])


def mapping(char: DMCharacter) -> dict:
    """What the motion loader needs: each joint's frame columns and hinges (JSON-ready)."""
    joints = []
    for j in char.joints[1:]:
        size = {"spherical": 4, "revolute": 1, "fixed": 0}[j.type]
        joints.append({"name": j.name, "type": j.type, "columns": list(range(1 + j.offset, 1 + j.offset + size)),
                       "hinges": [h[0] for h in hinges(j)], "sign": -1 if j.type == "revolute" else 1,
                       "diff_weight": j.diff_weight})
    return {"format": MAPPING_FORMAT, "version": 1, "character_file": Path(char.source).name,
            "frame_size": char.frame_size, "axis_change": "DeepMimic (x, y, z) -> MuJoCo (x, -z, y)",
            "root": {"body": char.joints[0].name, "position_columns": [1, 2, 3], "quaternion_columns": [4, 5, 6, 7],
                     "attach_offset_left_out": char.joints[0].attach.tolist(), "diff_weight": char.joints[0].diff_weight},
            "joints": joints,
            "end_effectors": [j.name for j in char.joints if j.end_effector],
            "fall_contact_bodies": [j.name for j, b in zip(char.joints, char.bodies) if b.fall_contact]}


def write_character(char: DMCharacter, out: str | Path) -> tuple[Path, Path]:
    """``out`` (.xml) and its mapping beside it (``<stem>.mapping.json``). A file that already holds what would be
    written is left alone; any other is replaced atomically (processes loading the character meanwhile read a
    whole file, the old or the new)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    side = out.with_name(out.stem + ".mapping.json")
    _write_if_changed(side, json.dumps(mapping(char), indent=1) + "\n")
    _write_if_changed(out, to_mjcf(char, out.stem))
    return out, side


def _write_if_changed(path: Path, text: str) -> None:
    if path.exists() and path.read_text() == text:
        return
    tmp = path.with_name(f"{path.name}.{os.getpid()}.part")
    tmp.write_text(text)
    tmp.replace(path)


# ------------------------------------------------------------------------------------------ frames
def frame_qpos(char: DMCharacter, model, frame: np.ndarray) -> np.ndarray:
    """The model's ``qpos`` for one motion frame (duration column first, as in the file)."""
    frame = np.asarray(frame, dtype=float)
    if frame.shape != (char.frame_size,):
        raise ValueError(f"a frame of {char.source} has {char.frame_size} numbers, got {frame.shape[-1]}")
    qpos = np.zeros(model.nq)
    qpos[0:3] = C @ frame[1:4]
    w, x, y, z = frame[4:8] / np.linalg.norm(frame[4:8])
    qpos[3:7] = (w, x, -z, y)
    for j in char.joints[1:]:
        cols = frame[1 + j.offset:]
        hs = hinges(j)
        if j.type == "spherical":
            w, x, y, z = cols[:4]
            angles = xyz_euler(quat_matrix(np.array([w, x, -z, y])))
        elif j.type == "revolute":
            angles = [hs[0][3] * cols[0]]
        else:
            continue
        for (hname, *_), a in zip(hs, angles):
            qpos[model.jnt_qposadr[model.joint(hname).id]] = a
    return qpos


def dm_joint_positions(char: DMCharacter, frame: np.ndarray) -> np.ndarray:
    """``[J, 3]`` world positions of every joint's origin by DeepMimic's own tree (``KinTree::JointWorldTrans``:
    attach · rotation down the chain), in DeepMimic's axes, without the root's attach offset."""
    frame = np.asarray(frame, dtype=float)
    world_r, world_p = [None] * len(char.joints), [None] * len(char.joints)
    for j in char.joints:
        if j.parent < 0:
            world_r[0], world_p[0] = quat_matrix(frame[1 + 3:1 + ROOT_SIZE]), frame[1:4].copy()
            continue
        cols = frame[1 + j.offset:]
        local = {"spherical": lambda: quat_matrix(cols[:4]),
                 "revolute": lambda: rot.axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), cols[0]), "fixed": lambda: np.eye(3)}[j.type]()
        pr, pp = world_r[j.parent], world_p[j.parent]
        world_p[j.id] = pp + pr @ j.attach
        world_r[j.id] = pr @ euler_matrix(j.attach_theta) @ local
    return np.stack(world_p)


def fk_errors(char: DMCharacter, model, frames: np.ndarray) -> np.ndarray:
    """Per frame, the largest distance (m) between a body's origin in the model (``mj_kinematics`` of
    :func:`frame_qpos`) and the same joint's origin by DeepMimic's tree (:func:`dm_joint_positions`)."""
    import mujoco

    data = mujoco.MjData(model)
    ids = [model.body(j.name).id for j in char.joints]
    out = []
    for f in np.asarray(frames, dtype=float):
        data.qpos[:] = frame_qpos(char, model, f)
        mujoco.mj_kinematics(model, data)
        ref = dm_joint_positions(char, f) @ C.T
        out.append(float(np.linalg.norm(data.xpos[ids] - ref, axis=1).max()))
    return np.array(out)
