"""Retargeting: a :class:`RawClip` (root + local joint quaternions) → our character's qpos.

* A spherical joint (three hinges x, y, z) takes intrinsic x-y-z Euler angles of its quaternion:
  ``a = atan2(-R12, R22), b = asin(R02), c = atan2(-R01, R00)``. Every rotation also has the
  second solution ``(a+π, π-b, c+π)``, and each angle may be shifted by 2π. We pick, per frame, the
  solution that minimises joint-limit violation, with a small penalty on jumps between frames so
  the angle trajectory stays continuous (a Viterbi pass over the candidates; a jump of 1° costs as
  much as 0.2° of violation). The chosen solution reproduces the rotation exactly either way.
* A hinge takes the twist of its quaternion about the hinge axis, ``2·atan2(q·axis, w)``, unwrapped
  over time and shifted by 2π towards its range.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial.transform import Rotation

from amprl.character import Character
from amprl.errors import MotionFormatError
from amprl.motion.raw import RawClip

JUMP_COST_PER_DEG = 0.2  # violation-degrees one degree of frame-to-frame jump costs


def _wrap(x):
    return (x + np.pi) % (2 * np.pi) - np.pi


def _violation(angles, low, high):
    """Sum over the last axis of how far angles are outside [low, high], degrees."""
    return np.degrees(np.maximum(low - angles, 0) + np.maximum(angles - high, 0)).sum(-1)


def euler_candidates(quat_wxyz: np.ndarray) -> np.ndarray:
    """All x-y-z Euler solutions for ``[T, 4]`` quaternions: ``[T, 2·27, 3]`` (two branches × 2π shifts)."""
    xyzw = quat_wxyz[:, [1, 2, 3, 0]]
    base = Rotation.from_quat(xyzw).as_euler("XYZ")  # intrinsic, b in [-π/2, π/2]
    alt = _wrap(base + np.array([np.pi, 0.0, np.pi]))
    alt[:, 1] = _wrap(np.pi - base[:, 1])
    branches = np.stack([base, alt], axis=1)  # [T, 2, 3]
    shifts = np.array(list(itertools.product((-2 * np.pi, 0.0, 2 * np.pi), repeat=3)))  # [27, 3]
    cands = branches[:, :, None, :] + shifts[None, None, :, :]
    return cands.reshape(len(quat_wxyz), -1, 3)


def choose_path(cands: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Viterbi over per-frame candidates ``[T, K, D]``: minimise violation + jump cost → ``[T, D]``."""
    T, K, _ = cands.shape
    unary = _violation(cands, low, high)  # [T, K]
    cost = unary[0].copy()
    back = np.zeros((T, K), dtype=np.int64)
    for t in range(1, T):
        jump = np.degrees(np.abs(cands[t][None, :, :] - cands[t - 1][:, None, :]).sum(-1))  # [K_prev, K]
        total = cost[:, None] + JUMP_COST_PER_DEG * jump
        back[t] = np.argmin(total, axis=0)
        cost = total[back[t], np.arange(K)] + unary[t]
    k = int(np.argmin(cost))
    path = np.empty((T, cands.shape[2]))
    for t in range(T - 1, -1, -1):
        path[t] = cands[t, k]
        k = back[t, k]
    return path


def hinge_angles(quat_wxyz: np.ndarray, axis: np.ndarray, low: float, high: float) -> np.ndarray:
    """Twist angle about ``axis`` for ``[T, 4]`` quaternions, unwrapped and shifted towards [low, high]."""
    twist = 2.0 * np.arctan2(quat_wxyz[:, 1:] @ axis, quat_wxyz[:, 0])
    twist = np.unwrap(_wrap(twist))
    shifts = np.array([-2 * np.pi, 0.0, 2 * np.pi])
    viol = [_violation(twist[:, None] + s, low, high).sum() + 1e-9 * abs(s) for s in shifts]
    return twist + shifts[int(np.argmin(viol))]


def retarget(clip: RawClip, character: Character) -> np.ndarray:
    """qpos ``[T, nq]`` of ``character`` for ``clip``."""
    T = len(clip.times)
    qpos = np.zeros((T, character.nq))
    qpos[:, 0:3] = clip.root_pos
    q = clip.root_quat.copy()
    # make the root quaternion sign continuous (q and -q are the same rotation)
    for t in range(1, T):
        if np.dot(q[t], q[t - 1]) < 0:
            q[t] = -q[t]
    qpos[:, 3:7] = q
    for g in character.joints:
        if g.body not in clip.local_quat:
            raise MotionFormatError(clip.path, f"no rotation for body '{g.body}' (joint '{g.name}')")
        lq = clip.local_quat[g.body]
        dofs = list(g.dofs)
        if g.spherical:
            angles = choose_path(euler_candidates(lq), character.dof_low[dofs], character.dof_high[dofs])
        else:
            d = dofs[0]
            angles = hinge_angles(lq, character.dof_axis[d], character.dof_low[d], character.dof_high[d])[:, None]
        qpos[:, 7 + np.array(dofs)] = angles
    return qpos
