"""The motion library on a torch device: clip sampling, interpolated states, forward kinematics, Φ and the
env's reset states, for ``env.warp_loop=device`` (the motion library sampling reference states
on the device).

The host :class:`~amprl.motion.library.MotionLibrary` and :class:`~amprl.character.Character` hold the
numbers; this class holds them as tensors and does the same arithmetic in torch: frames of every clip in
one table (a clip's times shifted past the previous clip's, so that one ``searchsorted`` finds the frame
pair of any clip), linear interpolation with slerp for the root rotation, wrap clips advanced by their
cycle offset, forward kinematics one body at a time over the batch, the geoms' lowest points, and the
reset-state rules of :func:`amprl.env.reset_states.reference_reset_states`. Times and interpolation are
float64 (as on the host); states come out float32. ``tests/unit/test_device_motion_library.py`` holds
each function to its host twin.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from amprl.env.device_features import DeviceFeatures, axis_angle_matrix, euler_xyz_matrix, quat_matrix, slerp
from amprl.env.reset_states import RESET_MAX_PENETRATION

class DeviceMotionLibrary:
    def __init__(self, lib, env, device: torch.device):
        c = self.character = lib.character
        self.device = device
        f64 = lambda a, dtype=torch.float64: torch.as_tensor(np.asarray(a), dtype=dtype, device=device)  # noqa: E731
        offsets = np.concatenate([[0.0], np.cumsum([m.length + 1.0 for m in lib.motions])[:-1]])
        self.times = f64(np.concatenate([m.times + o for m, o in zip(lib.motions, offsets)]))
        self.qpos = f64(np.concatenate([m.qpos for m in lib.motions]))
        self.qvel = f64(np.concatenate([m.qvel for m in lib.motions]))
        starts = np.concatenate([[0], np.cumsum([m.num_frames for m in lib.motions])[:-1]])
        self.first, self.last_pair = f64(starts, torch.int64), f64(starts + [m.num_frames - 2 for m in lib.motions], torch.int64)
        self.offsets, self.lengths, self.weights = f64(offsets), f64(lib.lengths), f64(lib.weights)
        self.wrap = f64([m.loop == "wrap" for m in lib.motions], torch.bool)
        self.cycle_offset = f64(np.stack([m.cycle_offset for m in lib.motions]))
        # forward kinematics and geometry tables (Character)
        self.parent = c._parent.tolist()
        self.body_pos, self.body_rot = f64(c._body_pos), f64(c._body_rot)
        self.sph_body, self.hinge_body = f64(c._sph_body, torch.int64), f64(c._hinge_body, torch.int64)
        self.hinge_axis = f64(c.dof_axis[c.hinge_dofs])
        self.spherical_dofs, self.hinge_dofs = f64(c.spherical_dofs, torch.int64), f64(c.hinge_dofs, torch.int64)
        self.geom_body, self.geom_pos, self.geom_mat = f64(c._geom_body, torch.int64), f64(c._geom_pos), f64(c._geom_mat)
        size, gtype = c._geom_size, c._geom_type
        self.sphere_drop = f64(np.where(gtype == mujoco.mjtGeom.mjGEOM_SPHERE, size[:, 0], 0.0))
        self.capsule = f64(gtype == mujoco.mjtGeom.mjGEOM_CAPSULE, torch.bool)
        self.box = f64(gtype == mujoco.mjtGeom.mjGEOM_BOX, torch.bool)
        self.geom_size = f64(size)
        self.dof_low, self.dof_high = f64(c.dof_low), f64(c.dof_high)
        self.features = DeviceFeatures(env, device)

    # ------------------------------------------------------------------------------- sampling
    def sample_motions(self, n: int, gen: torch.Generator) -> torch.Tensor:
        return torch.multinomial(self.weights, n, replacement=True, generator=gen)

    def sample_times(self, mids: torch.Tensor, gen: torch.Generator, tail: float = 0.0) -> torch.Tensor:
        span = (self.lengths[mids] - tail).clamp(min=0.0)
        return torch.rand(len(mids), generator=gen, device=self.device, dtype=torch.float64) * span

    def qpos_qvel(self, mids: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`amprl.motion.motion.Motion.qpos_qvel_at` of clips ``mids`` at times ``t`` (float64)."""
        length, wrap = self.lengths[mids], self.wrap[mids]
        cycles = torch.where(wrap, torch.floor(t / length), torch.zeros_like(t))
        phase = torch.where(wrap, t - cycles * length, torch.minimum(t.clamp(min=0.0), length))
        g = self.offsets[mids] + phase
        i0 = torch.searchsorted(self.times, g, right=True) - 1
        i0 = torch.minimum(torch.maximum(i0, self.first[mids]), self.last_pair[mids])
        i1 = i0 + 1
        w = ((g - self.times[i0]) / (self.times[i1] - self.times[i0])).clamp(0.0, 1.0)
        a, b = self.qpos[i0], self.qpos[i1]
        qpos = a + w[:, None] * (b - a)
        qpos = torch.cat([qpos[:, :3] + cycles[:, None] * self.cycle_offset[mids], slerp(a[:, 3:7], b[:, 3:7], w),
                          qpos[:, 7:]], dim=1)
        qvel = self.qvel[i0] + w[:, None] * (self.qvel[i1] - self.qvel[i0])
        return qpos, qvel

    # ------------------------------------------------------------------------------- kinematics
    def forward_kinematics(self, qpos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`amprl.character.Character.forward_kinematics` → (xpos ``[k, nbody, 3]``, xmat ``[k, nbody, 3, 3]``)."""
        k, nb = len(qpos), len(self.parent)
        dof = qpos[:, 7:]
        local = self.body_rot.expand(k, nb, 3, 3).clone()
        local[:, self.sph_body] = self.body_rot[self.sph_body] @ euler_xyz_matrix(dof[:, self.spherical_dofs])
        local[:, self.hinge_body] = self.body_rot[self.hinge_body] @ axis_angle_matrix(self.hinge_axis, dof[:, self.hinge_dofs])
        quat = qpos[:, 3:7] / torch.linalg.vector_norm(qpos[:, 3:7], dim=-1, keepdim=True)
        xpos = [torch.zeros(k, 3, dtype=qpos.dtype, device=self.device), qpos[:, 0:3]]
        xmat = [torch.eye(3, dtype=qpos.dtype, device=self.device).expand(k, 3, 3), quat_matrix(quat)]
        for b in range(2, nb):
            p = self.parent[b]
            xpos.append(xpos[p] + xmat[p] @ self.body_pos[b])
            xmat.append(xmat[p] @ local[:, b])
        return torch.stack(xpos, 1), torch.stack(xmat, 1)

    def lowest_z(self, xpos: torch.Tensor, xmat: torch.Tensor) -> torch.Tensor:
        """Lowest world z over the character's geoms ``[k]`` (:meth:`Character.geoms_lowest_z`, then the min)."""
        b = self.geom_body
        zrow = xmat[:, b, 2, :]  # [k, G, 3]
        gz = xpos[:, b, 2] + (zrow * self.geom_pos).sum(-1)
        frame_z = torch.einsum("kgj,gjl->kgl", zrow, self.geom_mat)  # world-z row of each geom frame
        size = self.geom_size
        capsule = frame_z[..., 2].abs() * size[:, 1] + size[:, 0]
        box = (frame_z.abs() * size).sum(-1)
        low = gz - self.sphere_drop - torch.where(self.capsule, capsule, 0.0) - torch.where(self.box, box, 0.0)
        return low.min(dim=1).values

    def amp_features(self, qpos: torch.Tensor, qvel: torch.Tensor) -> torch.Tensor:
        xpos, _ = self.forward_kinematics(qpos)
        return self.features.amp_features(qpos.float(), qvel.float(), xpos.float())

    # ------------------------------------------------------------------------------- the env's reset states
    def reset_states_at(self, mids: torch.Tensor, times: torch.Tensor, num_steps: int, dt: float, max_dof_vel: float):
        """:meth:`amprl.env.env.CharacterEnv.reset_states_at` → (qpos, qvel float32, Φ history ``[k, H, Φ]``)."""
        k, d = len(mids), self.character.num_dof
        past = torch.cat([times[:, None] - (num_steps - 1 - h) * dt for h in range(num_steps)], dim=1).reshape(-1)
        q_hist, v_hist = self.qpos_qvel(mids.repeat_interleave(num_steps), past)
        hist = self.amp_features(q_hist, v_hist).reshape(k, num_steps, -1)
        qpos, qvel = q_hist.reshape(k, num_steps, -1)[:, -1], v_hist.reshape(k, num_steps, -1)[:, -1]
        dofs, vel = qpos[:, 7 : 7 + d], qvel[:, 6 : 6 + d]
        clamped = torch.minimum(torch.maximum(dofs, self.dof_low), self.dof_high)
        outside = (clamped != dofs).any(dim=1) | (vel.abs() > max_dof_vel).any(dim=1)
        qpos = torch.cat([qpos[:, :7], clamped, qpos[:, 7 + d :]], dim=1)
        qvel = torch.cat([qvel[:, :6], vel.clamp(-max_dof_vel, max_dof_vel), qvel[:, 6 + d :]], dim=1)
        xpos, xmat = self.forward_kinematics(qpos)
        low = self.lowest_z(xpos, xmat)
        lift = torch.where(low < -RESET_MAX_PENETRATION, -low, torch.zeros_like(low))
        qpos = torch.cat([qpos[:, :2], qpos[:, 2:3] + lift[:, None], qpos[:, 3:]], dim=1)
        xpos = torch.cat([xpos[..., :2], xpos[..., 2:] + lift[:, None, None]], dim=-1)  # (the lift moves every body up)
        now = self.features.amp_features(qpos.float(), qvel.float(), xpos.float())  # Φ of the clamped, lifted state
        lifted = torch.cat([hist[:, :, :1] + lift[:, None, None].float(), hist[:, :, 1:]], dim=2)
        hist = torch.cat([lifted[:, :-1], torch.where(outside[:, None], now, lifted[:, -1])[:, None]], dim=1)
        return qpos.float(), qvel.float(), hist
