"""Vectorised quaternion helpers for the hot path (features, env, motion sampling).

Quaternions are (w, x, y, z) everywhere in amprl, float arrays of shape ``[..., 4]``; vectors are
``[..., 3]``. Everything broadcasts over leading dimensions. Off the hot path (loaders,
retargeting) ``scipy.spatial.transform`` is used instead; these exist because per-step feature
code must not pay scipy's object overhead for small batches.
"""

from __future__ import annotations

import numpy as np


def normalize(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (np.cross has ~10× the per-call overhead for small batches)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b (apply b first, then a)."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v by unit quaternions q."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def rotate_inv(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v by the inverse of unit quaternions q."""
    return rotate(conj(q), v)


def to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3), dtype=q.dtype)
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """axis ``[..., 3]`` (unit), angle ``[...]`` radians."""
    half = 0.5 * np.asarray(angle)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def about_z(angle: np.ndarray) -> np.ndarray:
    half = 0.5 * np.asarray(angle, dtype=np.float64)
    zeros = np.zeros_like(half)
    return np.stack([np.cos(half), zeros, zeros, np.sin(half)], axis=-1)


def heading_angle(q: np.ndarray) -> np.ndarray:
    """Yaw of the body's +x axis projected on the ground plane (z up), radians."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    fx = 1 - 2 * (y * y + z * z)
    fy = 2 * (x * y + w * z)
    return np.arctan2(fy, fx)


def log(q: np.ndarray) -> np.ndarray:
    """Rotation vector (axis × angle, angle in [0, π]) of unit quaternions."""
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-12), 2.0)
    return v * scale


def slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation between unit quaternions; t ``[...]`` in [0, 1]."""
    t = np.asarray(t)[..., None]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0, -b, b)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-8
    safe = np.where(small, 1.0, sin_theta)
    wa = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    wb = np.where(small, t, np.sin(t * theta) / safe)
    return normalize(wa * a + wb * b)


def euler_xyz_to_matrix(angles: np.ndarray) -> np.ndarray:
    """R = Rx(a)·Ry(b)·Rz(c) for intrinsic x-y-z angles ``[..., 3]`` (MuJoCo's three hinges) → ``[..., 3, 3]``
    (computed batch-last, contiguous over the batch; the result is a view of that layout)."""
    t = np.ascontiguousarray(np.moveaxis(np.asarray(angles), -1, 0))
    return np.moveaxis(euler_xyz_matrix_first(np.cos(t), np.sin(t)), (0, 1), (-2, -1))


def euler_xyz_matrix_first(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """:func:`euler_xyz_to_matrix` from the angles' cosines and sines ``[3, ...]`` → ``[3, 3, ...]``."""
    ca, cb, cc = c
    sa, sb, sc = s
    return np.array([[cb * cc, -cb * sc, sb],
                     [ca * sc + sa * sb * cc, ca * cc - sa * sb * sc, -sa * cb],
                     [sa * sc - ca * sb * cc, sa * cc + ca * sb * sc, ca * cb]])


def axis_angle_to_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues: unit axes ``[..., 3]`` (broadcast) and angles ``[...]`` → ``[..., 3, 3]``."""
    axis = np.broadcast_to(axis, np.shape(angle) + (3,))
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    c, s = np.cos(angle), np.sin(angle)
    t = 1 - c
    m = np.empty(np.shape(angle) + (3, 3))
    m[..., 0, 0] = c + x * x * t
    m[..., 0, 1] = x * y * t - z * s
    m[..., 0, 2] = x * z * t + y * s
    m[..., 1, 0] = y * x * t + z * s
    m[..., 1, 1] = c + y * y * t
    m[..., 1, 2] = y * z * t - x * s
    m[..., 2, 0] = z * x * t - y * s
    m[..., 2, 1] = z * y * t + x * s
    m[..., 2, 2] = c + z * z * t
    return m


def matrix_tan_norm(m: np.ndarray) -> np.ndarray:
    """6-D tangent-normal encoding: the rotated x axis then the rotated z axis ``[..., 6]``."""
    return np.concatenate([m[..., :, 0], m[..., :, 2]], axis=-1)


def quat_tan_norm(q: np.ndarray) -> np.ndarray:
    return matrix_tan_norm(to_matrix(q))


def heading_cos_sin(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of the heading (yaw of the projected +x axis) of ``[..., 4]`` quaternions.

    A body pointing straight up or down has no heading; it is taken as 0 there."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    fx = 1 - 2 * (y * y + z * z)
    fy = 2 * (x * y + w * z)
    norm = np.sqrt(fx * fx + fy * fy)
    flat = norm < 1e-9
    norm = np.where(flat, 1.0, norm)
    return np.where(flat, 1.0, fx / norm), np.where(flat, 0.0, fy / norm)


def unyaw(c: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``[..., 3]`` by minus the heading whose cos/sin are ``c, s`` (broadcast ``[...]``):
    world → heading frame. A 2-D rotation, far cheaper than a quaternion rotate."""
    out = np.empty(np.broadcast_shapes(v.shape, np.shape(c) + (1,)), dtype=np.result_type(v, c))
    out[..., 0] = c * v[..., 0] + s * v[..., 1]
    out[..., 1] = -s * v[..., 0] + c * v[..., 1]
    out[..., 2] = v[..., 2]
    return out


def quat_tan_norm_unyaw(q: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """6-D tangent-normal of rotations ``q`` seen from the heading frame (c, s): ``[..., 6]``."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    tx, ty, tz = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)
    nx, ny, nz = 2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)
    out = np.empty(q.shape[:-1] + (6,), dtype=q.dtype)
    out[..., 0] = c * tx + s * ty
    out[..., 1] = -s * tx + c * ty
    out[..., 2] = tz
    out[..., 3] = c * nx + s * ny
    out[..., 4] = -s * nx + c * ny
    out[..., 5] = nz
    return out
