"""Measurements of a clip on our character: joint-limit violations, foot height, foot sliding,
and the kinematic-replay parity of Φ (the numbers ``amprl motions inspect`` reports)."""

from __future__ import annotations

import mujoco
import numpy as np

from amprl.character import Character
from amprl.features import amp_features
from amprl.motion.motion import Motion
from amprl.state import state_from_mjdata


def joint_limit_violations_deg(character: Character, motion: Motion) -> dict[str, float]:
    """Per DoF, the largest excursion outside its range over the clip, degrees (only DoFs that break)."""
    q = motion.qpos[:, 7:]
    over = np.maximum(character.dof_low - q, 0) + np.maximum(q - character.dof_high, 0)
    worst = np.degrees(over.max(axis=0))
    return {n: round(float(v), 3) for n, v in zip(character.dof_names, worst) if v > 1e-9}


def min_foot_height(character: Character, motion: Motion) -> float:
    """Lowest point of any foot geom over the clip, metres (negative = below the floor)."""
    return float(character.lowest_point(motion.qpos).min())


CONTACT_HEIGHT = 0.02  # m: a foot whose lowest point is below this is on the ground (the clips' feet hover 0-1 cm)


def foot_contacts(character: Character, motion: Motion, contact_height: float = CONTACT_HEIGHT) -> dict[str, float]:
    """Per foot body: the share of the clip's frames in which it is on the ground (lowest point below
    ``contact_height``): a gait's duty factor, and a foot that never lands (0) or never lifts (1) shows."""
    low = character.geom_lowest_z(motion.qpos, character.foot_body_ids)  # [T, F]
    return {character.body_names[b - 1]: round(float(f), 4)
            for b, f in zip(character.foot_body_ids, (low < contact_height).mean(axis=0))}


def floor_penetration(character: Character, motion: Motion) -> tuple[float, str]:
    """The deepest any geom of the character goes into the floor over the clip (m, 0 if none) and its body."""
    low = character.geom_lowest_z(motion.qpos, np.arange(1, character.model.nbody))  # [T, B]
    b = int(np.argmin(low.min(axis=0)))
    return round(max(0.0, -float(low[:, b].min())), 6), character.body_names[b]


def foot_sliding(character: Character, motion: Motion, *, contact_height: float = 0.01, cycles: int = 3) -> np.ndarray:
    """Horizontal travel (m) of each foot during each of its ground contacts ``[num_contacts]``.

    A foot is in contact while its lowest point is below ``contact_height``. ``wrap`` clips are
    played for ``cycles`` cycles so a contact across the clip boundary is measured whole; contacts
    cut by the start or end of the played span are left out.
    """
    reps = cycles if motion.loop == "wrap" else 1
    times = np.concatenate([motion.times[:-1] + k * motion.length for k in range(reps)] + [[reps * motion.length]])
    qpos, _ = motion.qpos_qvel_at(np.minimum(times, reps * motion.length - 1e-9))
    low = character.geom_lowest_z(qpos, character.foot_body_ids)  # [T, F]
    xpos, _ = character.forward_kinematics(qpos[:, :3], qpos[:, 3:7], qpos[:, 7:])
    pos = xpos[:, character.foot_body_ids, :2]
    travel = []
    for f in range(low.shape[1]):
        contact = low[:, f] < contact_height
        edges = np.flatnonzero(np.diff(contact.astype(int)))
        starts = [e + 1 for e in edges if not contact[e]]
        for s in starts:
            e = s
            while e + 1 < len(contact) and contact[e + 1]:
                e += 1
            if e + 1 >= len(contact):
                break  # cut by the end
            seg = pos[s : e + 1, f]
            travel.append(float(np.linalg.norm(seg - seg[0], axis=-1).max()))
    return np.array(travel)


def replay_feature_error(character: Character, motion: Motion) -> float:
    """max |Φ_sim − Φ_library| over every frame: pose and velocity put into MjData, ``mj_forward``,
    Φ from the simulator's bodies, against Φ of the same frame from the motion library."""
    qpos, qvel = motion.qpos_qvel_at(motion.times)
    phi_lib = amp_features(character, motion.state_at(character, motion.times))
    m = character.model
    datas = []
    for q, v in zip(qpos, qvel):
        d = mujoco.MjData(m)
        d.qpos[:] = q
        d.qvel[:] = v
        mujoco.mj_forward(m, d)
        datas.append(d)
    phi_sim = amp_features(character, state_from_mjdata(character, datas))
    return float(np.abs(phi_sim.astype(np.float64) - phi_lib).max())
