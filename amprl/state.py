"""The kinematic state both the simulator and the motion library produce, and Φ consumes.

One type so that one feature function serves reference motion and simulation alike.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from amprl import rotations as rot
from amprl.character import Character


class KinematicState(NamedTuple):
    """All arrays share leading batch dims ``[...]``; world frame, SI units."""

    root_pos: np.ndarray  # [..., 3] m
    root_quat: np.ndarray  # [..., 4] (w, x, y, z)
    root_vel: np.ndarray  # [..., 3] m/s, world
    root_ang_vel: np.ndarray  # [..., 3] rad/s, world
    dof_pos: np.ndarray  # [..., D] rad
    dof_vel: np.ndarray  # [..., D] rad/s
    key_pos: np.ndarray  # [..., K, 3] m, world positions of the character's key bodies

    def index(self, idx) -> "KinematicState":
        return KinematicState(*(a[idx] for a in self))


def kinematic_state(character: Character, qpos: np.ndarray, qvel: np.ndarray, key_pos: np.ndarray) -> KinematicState:
    """From MuJoCo-convention qpos ``[..., ≥nq]`` / qvel ``[..., ≥nv]`` (root angular velocity in the
    root frame; entries past the character's, e.g. a ball, are ignored) and world key-body positions."""
    root_quat = rot.normalize(qpos[..., 3:7])
    d = character.num_dof
    return KinematicState(
        root_pos=qpos[..., 0:3],
        root_quat=root_quat,
        root_vel=qvel[..., 0:3],
        root_ang_vel=rot.rotate(root_quat, qvel[..., 3:6]),
        dof_pos=qpos[..., 7 : 7 + d],
        dof_vel=qvel[..., 6 : 6 + d],
        key_pos=key_pos,
    )


def state_from_qpos_qvel(character: Character, qpos: np.ndarray, qvel: np.ndarray) -> KinematicState:
    """Key-body positions from our forward kinematics (the motion library's side)."""
    key_pos = character.body_positions(qpos[..., 0:3], qpos[..., 3:7], qpos[..., 7 : 7 + character.num_dof],
                                       character.key_body_ids)
    return kinematic_state(character, qpos, qvel, key_pos)


def state_from_mjdata(character: Character, datas: list[mujoco.MjData]) -> KinematicState:
    """From simulator data (after ``mj_forward``/``mj_step``): the body positions MuJoCo computed."""
    qpos = np.stack([d.qpos for d in datas])
    qvel = np.stack([d.qvel for d in datas])
    return kinematic_state(character, qpos, qvel, np.stack([d.xpos[character.key_body_ids] for d in datas]))
