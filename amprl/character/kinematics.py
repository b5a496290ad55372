"""Forward kinematics of a character's tree, batched, in a structure-of-arrays layout.

Each body's rotation is held as ``[3, 3, N]`` and its position as ``[3, N]``: a 3×3 product down the tree is nine
contiguous multiply-adds over the batch instead of numpy's per-matrix loop over ``[N, 3, 3]`` stacks, which is
what the discriminator's reference batches (16,384 poses per D round under the authors' 32 steps) spent their
time in. Equal to MuJoCo's ``mj_kinematics`` (to rounding) for a tree of hinges at body origins (``tests/unit/
test_character.py`` holds it to MuJoCo; ``bench/reference_sampling.py`` times it against the stacked form).
"""

from __future__ import annotations

import numpy as np

from amprl import rotations as rot


def _mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``[3, 3, N] @ [3, 3, N]`` (or a constant ``[3, 3]`` on either side)."""
    sa = "ij" if a.ndim == 2 else "ijn"
    sb = "jk" if b.ndim == 2 else "jkn"
    return np.einsum(f"{sa},{sb}->ikn", a, b)


def _last(m: np.ndarray) -> np.ndarray:
    """``[N, 3, 3]`` → a ``[3, 3, N]`` view."""
    return np.moveaxis(m, 0, -1)


class KinematicTree:
    """The tables of a tree whose body 1 is the free root and whose other joints are hinges at body origins.

    ``joints[b]``: ``("sph", dofs)`` (three hinges about x, y, z: intrinsic x-y-z Euler angles), ``("hinge", dof)``
    or ``None`` (a body fixed to its parent)."""

    def __init__(self, parent: np.ndarray, body_pos: np.ndarray, body_rot: np.ndarray, joints: list,
                 dof_axis: np.ndarray):
        self.parent = parent
        self.body_pos = body_pos
        self.body_rot = [None if np.array_equal(r, np.eye(3)) else r for r in body_rot]  # None: identity
        self.joints = joints
        self.dof_axis = dof_axis

    @classmethod
    def from_model(cls, m, spherical_dofs: np.ndarray, hinge_dofs: np.ndarray) -> "KinematicTree":
        """From an ``MjModel`` whose joint 0 is the free root and joints 1.. are hinges at their body origins (DoF
        ``i`` = joint ``i + 1``); ``spherical_dofs`` ``[S, 3]``: the x, y, z hinges of each spherical joint."""
        dof_body = m.jnt_bodyid[1:]
        joints: list = [None] * m.nbody
        for dofs in spherical_dofs:
            joints[dof_body[dofs[0]]] = ("sph", np.asarray(dofs))
        for d in hinge_dofs:
            joints[dof_body[d]] = ("hinge", int(d))
        return cls(m.body_parentid.copy(), m.body_pos.copy(), rot.to_matrix(m.body_quat.copy()), joints,
                   m.jnt_axis[1:].astype(np.float64))

    def local(self, b: int, angles: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray | None:
        """Body ``b``'s rotation in its parent's frame ``[3, 3, n]`` or ``[3, 3]`` (None: identity), from the DoF
        angles ``[D, n]`` and their cosines and sines."""
        j, r0 = self.joints[b], self.body_rot[b]
        if j is None:
            return r0
        kind, dofs = j
        r = (rot.euler_xyz_matrix_first(c[dofs], s[dofs]) if kind == "sph"
             else np.ascontiguousarray(_last(rot.axis_angle_to_matrix(self.dof_axis[dofs], angles[dofs]))))
        return r if r0 is None else _mul(r0, r)

    def solve(self, root_pos: np.ndarray, root_quat: np.ndarray, dof_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Batch ``[N]`` of root positions ``[N, 3]``, quaternions ``[N, 4]`` and DoF angles ``[N, D]`` → world
        positions ``[nbody, 3, N]`` and rotations ``[nbody, 3, 3, N]`` (world body at index 0; parents come
        before their children, as MuJoCo orders bodies)."""
        n, nb = len(root_pos), len(self.parent)
        angles = np.asarray(dof_pos, dtype=np.float64).T  # [D, N]
        c, s = np.cos(angles), np.sin(angles)
        xpos = np.empty((nb, 3, n))
        xmat = np.empty((nb, 3, 3, n))
        xpos[0] = 0.0
        xmat[0] = np.eye(3)[:, :, None]
        xpos[1] = np.asarray(root_pos, dtype=np.float64).T
        xmat[1] = _last(rot.to_matrix(rot.normalize(np.asarray(root_quat, dtype=np.float64))))
        for b in range(2, nb):
            p = self.parent[b]
            xpos[b] = xpos[p] + np.einsum("ijn,j->in", xmat[p], self.body_pos[b])
            loc = self.local(b, angles, c, s)
            xmat[b] = xmat[p] if loc is None else _mul(xmat[p], loc)
        return xpos, xmat
