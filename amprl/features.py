"""The AMP feature map Φ (paper §5.3): one function for motion data and simulated states.

Everything is expressed in the character's *heading frame*: origin at the root (pelvis), x along
the root's +x axis projected on the ground, z up. For the humanoid (28 DoF, 8 spherical joints,
4 hinges, 4 key bodies) ``Φ`` has 105 numbers, in this order:

=====  =========================================================  ====  ======
slot   content                                                    dim   units
=====  =========================================================  ====  ======
0      root height above the ground (world z)                     1     m
1-6    root rotation with heading removed, 6-D tangent-normal     6     –
       (the rotated x axis then the rotated z axis)
7-9    root linear velocity in the heading frame                  3     m/s
10-12  root angular velocity in the heading frame                 3     rad/s
13-60  spherical joint rotations, 6-D tangent-normal each (8×6)   48    –
61-64  hinge joint angles (knees, elbows)                         4     rad
65-92  joint velocities, one per DoF (hinge rates, MJCF order)    28    rad/s
93-104 key body positions (right hand, left hand, right foot,     12    m
       left foot) relative to the root, in the heading frame
=====  =========================================================  ====  ======

Φ does not depend on the character's heading or horizontal position, by construction. With ``world_root``
(``env.world_root``, the authors' single-clip setting: ``enable_amp_obs_local_root`` false in
DeepMimicCore/scenes/SceneImitateAMP.cpp) slots 1-12 — the root's rotation and its linear and angular velocity
— are in world axes instead, so Φ says which way the character faces and moves, and D can tell a walk that
has turned away from the clip's heading from the clip; the key body positions stay in the heading frame, as
theirs do.
"""

from __future__ import annotations

import numpy as np

from amprl import rotations as rot
from amprl.character import Character
from amprl.state import KinematicState


def amp_feature_dim(character: Character) -> int:
    s, h, d, k = len(character.spherical_dofs), len(character.hinge_dofs), character.num_dof, len(character.key_body_ids)
    return 1 + 6 + 3 + 3 + 6 * s + h + d + 3 * k


def root_frame(c: np.ndarray, s: np.ndarray, world_root: bool) -> tuple[np.ndarray, np.ndarray]:
    """The (cos, sin) the root's own rotation and velocities are seen from: the heading's, or the world's."""
    return (np.ones_like(c), np.zeros_like(s)) if world_root else (c, s)


def amp_features(character: Character, state: KinematicState, world_root: bool = False) -> np.ndarray:
    """Φ(s) for a batch of states: ``[..., amp_feature_dim]`` float32 (``world_root``: see the module)."""
    c, s = rot.heading_cos_sin(state.root_quat)
    c1, s1 = c[..., None], s[..., None]
    cr, sr = root_frame(c, s, world_root)
    sph = rot.matrix_tan_norm(rot.euler_xyz_to_matrix(state.dof_pos[..., character.spherical_dofs]))
    parts = (
        state.root_pos[..., 2:3],
        rot.quat_tan_norm_unyaw(state.root_quat, cr, sr),  # root rotation with heading removed (or not)
        rot.unyaw(cr, sr, state.root_vel),
        rot.unyaw(cr, sr, state.root_ang_vel),
        sph.reshape(sph.shape[:-2] + (-1,)),
        state.dof_pos[..., character.hinge_dofs],
        state.dof_vel,
        rot.unyaw(c1, s1, state.key_pos - state.root_pos[..., None, :]).reshape(state.key_pos.shape[:-2] + (-1,)),
    )
    return np.concatenate(parts, axis=-1).astype(np.float32)
