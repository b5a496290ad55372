"""Reference state initialisation: the states an episode starts from, taken from the clips and made safe to start
from. :mod:`amprl.env.device_library` applies the same rules on the device (``DeviceMotionLibrary.reset_states_at``).

Joint angles outside the character's ranges (acrobatic clips break hip limits by up to 65°) are clamped into them,
and hinge rates are clamped to ``max_dof_vel`` (near gimbal lock an Euler-hinge chain has rates of 80+ rad/s that
blew up the solver in 1 of ~5k resets); and the root is lifted when the pose is deeper than
``RESET_MAX_PENETRATION`` in the floor (a lift changes only Φ's root-height slot, which is corrected).
"""

from __future__ import annotations

import numpy as np

from amprl.character import Character
from amprl.features import amp_features
from amprl.motion.library import MotionLibrary
from amprl.state import state_from_qpos_qvel

RESET_MAX_PENETRATION = 0.01  # m: a reference pose deeper in the floor than this is lifted out


def reference_reset_states(c: Character, lib: MotionLibrary, mids: np.ndarray, times: np.ndarray, num_steps: int,
                           dt: float, max_dof_vel: float, world_root: bool):
    """States at ``times`` of clips ``mids``: (qpos, qvel, Φ history ``[k, num_steps, Φ]`` ending at ``times``),
    vectorised, with the rules above applied."""
    H, k = num_steps, len(mids)
    qpos, qvel = lib.qpos_qvel(mids, times)
    hist = lib.amp_obs(mids, times - (H - 1) * dt, H, dt).reshape(k, H, -1)
    dofs = qpos[:, 7 : 7 + c.num_dof]
    clamped = np.clip(dofs, c.dof_low, c.dof_high)
    vel = qvel[:, 6 : 6 + c.num_dof]
    outside = np.any(clamped != dofs, axis=1) | np.any(np.abs(vel) > max_dof_vel, axis=1)
    qpos[:, 7 : 7 + c.num_dof] = clamped
    qvel[:, 6 : 6 + c.num_dof] = np.clip(vel, -max_dof_vel, max_dof_vel)
    low = c.geoms_lowest_z(qpos).min(axis=1)
    lift = np.where(low < -RESET_MAX_PENETRATION, -low, 0.0)
    qpos[:, 2] += lift
    hist[:, :, 0] += lift[:, None].astype(np.float32)
    if outside.any():  # the current state changed: its Φ comes from the clamped pose
        hist[outside, -1] = amp_features(c, state_from_qpos_qvel(c, qpos[outside], qvel[outside]), world_root)
    return qpos, qvel, hist
