"""The project's own default clip: a walk made by a parametric gait model (no downloaded data).

Model (one gait cycle of ``period`` seconds; the left leg runs half a cycle behind the right; the
phase ``φ ∈ [0, 1)`` of a leg is in stance for ``φ < duty`` and in swing after):

* **Foot path** relative to the hip, in the leg's sagittal plane. Stance: the foot moves back at
  constant speed from ``+step`` to ``-step`` at the pelvis height ``h(t)``. Swing: forward along a
  cubic Hermite whose end slopes equal the stance speed (so the foot leaves and meets the ground
  with zero speed relative to the ground), lifted by ``clearance · sin²(π u)``.
* **Hip pitch and knee** are the two-link inverse kinematics of that path (thigh and shin lengths
  read from the model); the knee always bends forward (positive angle).
* **Ankle pitch/roll** keep the sole parallel to the floor: ``-(hip_y + knee)`` and ``-hip_x``.
* **Pelvis bob**: ``h(t) = height + bob · cos(4π(φ_R − duty/2))`` — highest at each mid-stance.
  **Pelvis sway**: both hips roll by ``sway · cos(2π(φ_R − duty/2))``, which moves the pelvis over
  the stance foot.
* **Arms** swing opposite to the legs (``arm_swing`` × the other leg's hip pitch), elbows bent;
  the chest counter-twists by ``chest_twist``.
* **Root**: height puts the lowest foot point exactly on the floor; horizontal position is
  integrated so the stance foot (the lower one) does not move: ``root(t) = root(t-1) +
  foot_rel(t-1) − foot_rel(t)``. Root advance is therefore exactly what the stance leg gives.

Deterministic: the same parameters give the same clip bit for bit. The cycle is closed (the last
frame is the first frame shifted by one cycle's advance) and the clip is a ``wrap`` clip.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from amprl.character import Character, load_character
from amprl.motion.motion import Motion, compute_qvel


@dataclass(frozen=True)
class GaitParams:
    period: float = 1.1  # s per full cycle (two steps)
    fps: float = 60.0
    duty: float = 0.6  # fraction of the cycle a foot is on the ground
    step: float = 0.28  # m, foot excursion in front of / behind the hip
    height: float = 0.7955  # m, mean hip-to-ankle height
    bob: float = 0.0195  # m, pelvis bob amplitude
    clearance: float = 0.1  # m, swing foot lift
    max_reach: float = 0.825  # m, hip-to-ankle distance never exceeds this (knee never locks)
    sway: float = 0.04  # rad of hip roll
    arm_swing: float = 0.7  # shoulder pitch per rad of (opposite) hip pitch
    arm_abduction: float = 0.12  # rad, arms away from the body
    elbow: float = -0.45  # rad, mean elbow bend
    chest_twist: float = 0.06  # rad
    chest_lean: float = 0.05  # rad forward


def foot_path(phase: np.ndarray, p: GaitParams) -> tuple[np.ndarray, np.ndarray]:
    """Foot (ankle) x forward and lift above the stance height, relative to the hip."""
    S, d = p.step, p.duty
    x = np.empty_like(phase)
    lift = np.zeros_like(phase)
    st = phase < d
    x[st] = S - 2 * S * phase[st] / d
    u = (phase[~st] - d) / (1 - d)
    m = -2 * S / d * (1 - d)  # stance foot speed in swing-u units (backwards)
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    x[~st] = h00 * (-S) + h10 * m + h01 * S + h11 * m
    lift[~st] = p.clearance * np.sin(np.pi * u) ** 2
    return x, lift


def leg_ik(x: np.ndarray, z: np.ndarray, l1: float, l2: float, max_reach: float):
    """Hip pitch and knee (rad) that put the ankle at (x forward, z up) from the hip."""
    r2 = x**2 + z**2
    too_far = r2 > max_reach**2
    z = np.where(too_far, -np.sqrt(np.maximum(max_reach**2 - x**2, 1e-6)), z)  # lift, never lower
    r2 = x**2 + z**2
    knee = np.arccos(np.clip((r2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0))
    # thigh direction at hip angle θ is (-sin θ, -cos θ); the knee adds to θ for the shin
    phi = np.arctan2(-x, -z)
    hip = phi - np.arctan2(l2 * np.sin(knee), l1 + l2 * np.cos(knee))
    return hip, knee


def joint_angles(times: np.ndarray, p: GaitParams, character: Character) -> np.ndarray:
    """DoF angles ``[T, D]`` at ``times``."""
    idx = {n: i for i, n in enumerate(character.dof_names)}
    l1 = float(np.linalg.norm(character.model.body("right_shin").pos))
    l2 = float(np.linalg.norm(character.model.body("right_foot").pos))
    q = np.zeros((len(times), character.num_dof))
    phase_r = (times / p.period) % 1.0
    phase_l = (phase_r + 0.5) % 1.0
    sway = p.sway * np.cos(2 * np.pi * (phase_r - p.duty / 2))
    height = p.height + p.bob * np.cos(4 * np.pi * (phase_r - p.duty / 2))
    hips = {}
    for side, ph in (("right", phase_r), ("left", phase_l)):
        x, lift = foot_path(ph, p)
        hip, knee = leg_ik(x, -height + lift, l1, l2, p.max_reach)
        hips[side] = hip
        q[:, idx[f"{side}_hip_y"]] = hip
        q[:, idx[f"{side}_knee"]] = knee
        q[:, idx[f"{side}_ankle_y"]] = -(hip + knee)
        q[:, idx[f"{side}_hip_x"]] = sway
        q[:, idx[f"{side}_ankle_x"]] = -sway
    for side, other, sign in (("right", "left", -1.0), ("left", "right", 1.0)):
        q[:, idx[f"{side}_shoulder_y"]] = p.arm_swing * hips[other]
        q[:, idx[f"{side}_shoulder_x"]] = sign * p.arm_abduction
        q[:, idx[f"{side}_elbow"]] = p.elbow + 0.25 * p.elbow * np.sin(2 * np.pi * phase_r) * sign
    q[:, idx["abdomen_z"]] = p.chest_twist * np.sin(2 * np.pi * (phase_r - p.duty / 2))
    q[:, idx["abdomen_y"]] = p.chest_lean
    return q


def synth_walk(params: GaitParams | None = None, character: Character | None = None) -> Motion:
    """One closed cycle of the parametric walk as a ``wrap`` :class:`Motion`."""
    p = params or GaitParams()
    character = character or load_character()
    n = int(round(p.period * p.fps))
    times = np.arange(n + 1) / p.fps
    qpos = np.zeros((n + 1, character.nq))
    qpos[:, 3] = 1.0
    qpos[:, 7:] = joint_angles(times, p, character)
    # Foot geometry relative to the root, with the root at the origin (orientation stays identity).
    low = character.geom_lowest_z(qpos, character.foot_body_ids)  # [T, 2]
    rel = np.stack([character.forward_kinematics(qpos[t, :3], qpos[t, 3:7], qpos[t, 7:])[0][character.foot_body_ids, :2]
                    for t in range(n + 1)])  # [T, 2, 2]
    qpos[:, 2] = -low.min(axis=1)
    stance = np.argmin(low, axis=1)
    for t in range(1, n + 1):
        s = stance[t]
        qpos[t, :2] = qpos[t - 1, :2] + rel[t - 1, s] - rel[t, s]
    qpos[:, 1] -= qpos[:, 1].mean()  # centre the sway on y = 0
    return Motion(
        name="synth_walk",
        times=times,
        qpos=qpos,
        qvel=compute_qvel(times, qpos),
        loop="wrap",
        source=f"amprl.motion.synth:synth_walk({asdict(p)})",
        character=character.spec.name,
    )
