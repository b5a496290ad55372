"""Policy observation (paper §6.1), vectorised over envs, in the character's heading frame.

Layout for the humanoid (15 bodies, root = pelvis), 223 numbers, then the task's goal features:

=========  ==========================================================  =====
slots      content                                                     dim
=========  ==========================================================  =====
0          root height (world z), m                                    1
1-42       positions of the 14 non-root bodies relative to the root    42
43-132     rotations of all 15 bodies, 6-D tangent-normal              90
133-177    linear velocities of all 15 bodies (body origin), m/s       45
178-222    angular velocities of all 15 bodies, rad/s                  45
223-       goal features of the task (see each task)                   task
=========  ==========================================================  =====

Body velocities come from MuJoCo's ``cvel`` (spatial velocity about the subtree centre of mass):
``v_body = v_cvel + ω × (xpos_body − subtree_com_root)``.
"""

from __future__ import annotations

import numpy as np

from amprl import rotations as rot


def body_obs_dim(num_bodies: int) -> int:
    return 1 + 3 * (num_bodies - 1) + 6 * num_bodies + 3 * num_bodies + 3 * num_bodies


def body_linear_velocity(xpos: np.ndarray, cvel: np.ndarray, com: np.ndarray) -> np.ndarray:
    """``[N, B, 3]`` world linear velocity of body origins from cvel ``[N, B, 6]`` and the subtree com ``[N, 3]``."""
    return cvel[..., 3:] + rot.cross(cvel[..., :3], xpos - com[:, None, :])


def policy_body_obs(xpos: np.ndarray, xquat: np.ndarray, cvel: np.ndarray, com: np.ndarray,
                    world_root: bool = False) -> np.ndarray:
    """xpos ``[N, B, 3]``, xquat ``[N, B, 4]``, cvel ``[N, B, 6]`` of the character's bodies (root first)
    and the subtree com ``[N, 3]`` → ``[N, body_obs_dim(B)]`` float32. ``world_root`` (``env.world_root``):
    the root's own rotation and linear and angular velocity in world axes, every other body's in the heading
    frame (the authors' ``RecordWorldRootRot`` true, DeepMimicCore/sim/CtController.cpp, in the controller
    files of their single-clip runs), so the policy sees which way it faces."""
    n, b = xpos.shape[:2]
    root = xpos[:, 0, :]
    c, s = rot.heading_cos_sin(xquat[:, 0, :])
    c1, s1 = c[:, None], s[:, None]
    rel = rot.unyaw(c1, s1, xpos[:, 1:] - root[:, None, :])
    world_lin = body_linear_velocity(xpos, cvel, com)
    local_rot = rot.quat_tan_norm_unyaw(xquat, c1, s1)
    lin = rot.unyaw(c1, s1, world_lin)
    ang = rot.unyaw(c1, s1, cvel[..., :3])
    if world_root:  # (the root's row as the world sees it)
        local_rot[:, 0] = rot.quat_tan_norm(xquat[:, 0])
        lin[:, 0], ang[:, 0] = world_lin[:, 0], cvel[:, 0, :3]
    out = np.empty((n, body_obs_dim(b)), dtype=np.float32)
    out[:, 0] = root[:, 2]
    i = 1
    for part in (rel, local_rot, lin, ang):
        w = part.shape[1] * part.shape[2]
        out[:, i : i + w] = part.reshape(n, w)
        i += w
    return out
