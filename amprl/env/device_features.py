"""The per-step numbers of :class:`~amprl.env.env.CharacterEnv` as torch on the Warp device: the policy
observation (:mod:`amprl.env.observations`), Φ (:mod:`amprl.features`) and the heading reward
(:mod:`amprl.tasks.heading`), for ``env.warp_loop=device``.

Same layouts, same formulas, float32 where the numpy versions are float64 inside; the device loop's
test holds each of them to its numpy twin on the same state (``tests/unit/test_warp_device_loop.py``).
Written with ``torch.stack`` instead of the numpy versions' preallocate-and-assign (the fast form for
small host batches): on a device every assignment would be a kernel of its own.
"""

from __future__ import annotations

import torch


def cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return torch.linalg.cross(*torch.broadcast_tensors(a, b), dim=-1)


def rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors ``v [..., 3]`` by unit quaternions ``q [..., 4]`` (w, x, y, z)."""
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + q[..., :1] * t + cross(u, t)


def heading_cos_sin(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """cos, sin of the yaw of the body's projected +x axis (0 for a body pointing straight up or down).

    "Straight up" is the host's test (projected length under 1e-9) widened to the dtype's rounding: in float32 the
    projection of an upright axis comes out ~1e-7, not 0, and its sign would pick a heading of 0 or π at random."""
    w, x, y, z = q.unbind(-1)
    fx, fy = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z)
    norm = torch.sqrt(fx * fx + fy * fy)
    flat = norm < max(1e-9, 16 * torch.finfo(norm.dtype).eps)
    norm = torch.where(flat, torch.ones_like(norm), norm)
    return torch.where(flat, torch.ones_like(fx), fx / norm), torch.where(flat, torch.zeros_like(fy), fy / norm)


def unyaw(c: torch.Tensor, s: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """World → heading frame: rotate ``v [..., 3]`` by minus the heading (c, s broadcast over ``[...]``)."""
    return torch.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1], v[..., 2]], dim=-1)


def quat_tan_norm_unyaw(q: torch.Tensor, c: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """6-D tangent-normal of rotations ``q`` seen from the heading frame (c, s)."""
    w, x, y, z = q.unbind(-1)
    tx, ty, tz = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)
    nx, ny, nz = 2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)
    return torch.stack([c * tx + s * ty, -s * tx + c * ty, tz, c * nx + s * ny, -s * nx + c * ny, nz], dim=-1)


def quat_matrix(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``[..., 3, 3]`` of unit quaternions (w, x, y, z) (:func:`amprl.rotations.to_matrix`)."""
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], dim=-1).reshape(q.shape[:-1] + (3, 3))


def euler_xyz_matrix(a: torch.Tensor) -> torch.Tensor:
    """R = Rx(a)·Ry(b)·Rz(c) for angles ``[..., 3]`` (:func:`amprl.rotations.euler_xyz_to_matrix`)."""
    (ca, cb, cc), (sa, sb, sc) = torch.cos(a).unbind(-1), torch.sin(a).unbind(-1)
    return torch.stack([
        cb * cc, -cb * sc, sb,
        ca * sc + sa * sb * cc, ca * cc - sa * sb * sc, -sa * cb,
        sa * sc - ca * sb * cc, sa * cc + ca * sb * sc, ca * cb], dim=-1).reshape(a.shape[:-1] + (3, 3))


def axis_angle_matrix(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rodrigues (:func:`amprl.rotations.axis_angle_to_matrix`): axes ``[..., 3]``, angles ``[...]``."""
    x, y, z = axis.unbind(-1)
    c, s = torch.cos(angle), torch.sin(angle)
    t = 1 - c
    return torch.stack([
        c + x * x * t, x * y * t - z * s, x * z * t + y * s,
        y * x * t + z * s, c + y * y * t, y * z * t - x * s,
        z * x * t - y * s, z * y * t + x * s, c + z * z * t], dim=-1).reshape(angle.shape + (3, 3))


def slerp(a: torch.Tensor, b: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """:func:`amprl.rotations.slerp` between unit quaternions ``[N, 4]``, weights ``[N]``."""
    dot = (a * b).sum(-1, keepdim=True)
    b = torch.where(dot < 0, -b, b)
    theta = torch.arccos(dot.abs().clamp(max=1.0))
    sin = torch.sin(theta)
    small = sin < 1e-8
    safe = torch.where(small, torch.ones_like(sin), sin)
    w = w[:, None]
    wa = torch.where(small, 1.0 - w, torch.sin((1.0 - w) * theta) / safe)
    wb = torch.where(small, w, torch.sin(w * theta) / safe)
    q = wa * a + wb * b
    return q / torch.linalg.vector_norm(q, dim=-1, keepdim=True)


class DeviceFeatures:
    """The character's constants on the device, and the per-step functions over batched state views.

    ``xpos``, ``xquat``, ``cvel`` are the simulator's arrays ``[N, nbody, ·]`` (world body first)."""

    def __init__(self, env, device: torch.device):
        c = env.character
        t = lambda a, dtype=torch.float32: torch.as_tensor(a, dtype=dtype, device=device)  # noqa: E731
        self.num_dof = c.num_dof
        self.nb1 = env.num_bodies + 1
        self.body_mass = t(env._body_mass)
        self.body_ipos = t(env._body_ipos)
        self.key_body_ids = t(c.key_body_ids, torch.int64)
        self.spherical_dofs = t(c.spherical_dofs, torch.int64)
        self.hinge_dofs = t(c.hinge_dofs, torch.int64)
        self.world_root = bool(env.world_root)  # (env.world_root: the root's rotation and velocities in world axes)

    # ------------------------------------------------------------------------ centre of mass
    def com_and_xipos(self, xpos, xquat):
        """Character centre of mass ``[N, 3]`` (the point cvel refers to) and body centres of mass."""
        bx, bq = xpos[:, 1 : self.nb1], xquat[:, 1 : self.nb1]
        xipos = bx + rotate(bq, self.body_ipos)
        return torch.einsum("nbi,b->ni", xipos, self.body_mass) / self.body_mass.sum(), xipos

    def com_vel(self, xpos, xquat, cvel) -> torch.Tensor:
        com, xipos = self.com_and_xipos(xpos, xquat)
        c = cvel[:, 1 : self.nb1]
        v = c[..., 3:] + cross(c[..., :3], xipos - com[:, None, :])
        return torch.einsum("nbi,b->ni", v, self.body_mass) / self.body_mass.sum()

    @staticmethod
    def _tan_norm(m: torch.Tensor) -> torch.Tensor:
        """6-D tangent-normal: the first then the third column of rotation matrices ``[..., 3, 3]``."""
        return torch.cat([m[..., :, 0], m[..., :, 2]], dim=-1)

    # ------------------------------------------------------------------------ observation, Φ
    def body_obs(self, xpos, xquat, cvel) -> torch.Tensor:
        """:func:`amprl.env.observations.policy_body_obs` ``[N, body_obs_dim]``."""
        com, _ = self.com_and_xipos(xpos, xquat)
        bx, bq, bc = xpos[:, 1 : self.nb1], xquat[:, 1 : self.nb1], cvel[:, 1 : self.nb1]
        root = bx[:, 0]
        c, s = heading_cos_sin(bq[:, 0])
        n = len(bx)
        rel = unyaw(c[:, None], s[:, None], bx[:, 1:] - root[:, None, :])
        c1, s1 = c[:, None].expand(n, bx.shape[1]), s[:, None].expand(n, bx.shape[1])
        if self.world_root:  # (the root's row seen from the world)
            first = torch.arange(bx.shape[1], device=bx.device) == 0
            c1, s1 = torch.where(first, torch.ones_like(c1), c1), torch.where(first, torch.zeros_like(s1), s1)
        local_rot = quat_tan_norm_unyaw(bq, c1, s1)
        lin = unyaw(c1, s1, bc[..., 3:] + cross(bc[..., :3], bx - com[:, None, :]))
        ang = unyaw(c1, s1, bc[..., :3])
        return torch.cat([root[:, 2:3], *(p.reshape(n, -1) for p in (rel, local_rot, lin, ang))], dim=1)

    def amp_features(self, qpos, qvel, xpos) -> torch.Tensor:
        """:func:`amprl.features.amp_features` of the simulated state ``[N, Φ]``."""
        d = self.num_dof
        root_pos = qpos[:, 0:3]
        root_quat = qpos[:, 3:7] / torch.linalg.vector_norm(qpos[:, 3:7], dim=-1, keepdim=True)
        dof_pos, n = qpos[:, 7 : 7 + d], len(qpos)
        c, s = heading_cos_sin(root_quat)
        cr, sr = (torch.ones_like(c), torch.zeros_like(s)) if self.world_root else (c, s)
        key = xpos[:, self.key_body_ids] - root_pos[:, None, :]
        return torch.cat([
            root_pos[:, 2:3],
            quat_tan_norm_unyaw(root_quat, cr, sr),
            unyaw(cr, sr, qvel[:, 0:3]),
            unyaw(cr, sr, rotate(root_quat, qvel[:, 3:6])),
            self._tan_norm(euler_xyz_matrix(dof_pos[:, self.spherical_dofs])).reshape(n, -1),
            dof_pos[:, self.hinge_dofs],
            qvel[:, 6 : 6 + d],
            unyaw(c[:, None], s[:, None], key).reshape(n, -1),
        ], dim=1)


def heading_reward(direction_xy, speed, com_vel, zero_unless_advancing: bool) -> torch.Tensor:
    """:func:`amprl.tasks.heading.heading_reward` on the device."""
    along = (direction_xy * com_vel[:, :2]).sum(dim=1)
    r = torch.exp(-0.25 * (speed - along) ** 2)
    return torch.where(along > 0, r, torch.zeros_like(r)) if zero_unless_advancing else r
