"""A character = an MJCF file plus the facts the rest of amprl needs about it.

Nothing outside this module hard-codes a body or DoF index: the env, the features, the motion
library and the retargeting all read them from a :class:`Character`.

DoF layout of the humanoid (``qpos[7:]`` and ``qvel[6:]``, 28 DoF, in MJCF joint order):
``abdomen_xyz, neck_xyz, right_shoulder_xyz, right_elbow, left_shoulder_xyz, left_elbow,
right_hip_xyz, right_knee, right_ankle_xyz, left_hip_xyz, left_knee, left_ankle_xyz``.
A spherical joint is three hinges (x, y, z body axes; intrinsic x-y-z Euler angles); knees and
elbows are one hinge about +y. ``qpos[0:3]`` is the root (pelvis) position in world, ``qpos[3:7]``
its orientation (w, x, y, z); ``qvel[0:3]`` the root linear velocity in world and ``qvel[3:6]`` its
angular velocity in the root's own frame (MuJoCo's free-joint convention).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from amprl import rotations as rot
from amprl.character.kinematics import KinematicTree
from amprl.errors import CharacterError


@dataclass(frozen=True)
class JointGroup:
    """One anatomical joint: a 3-hinge spherical joint or a single hinge."""

    name: str  # e.g. "right_hip" or "right_knee"
    body: str  # the child body it moves
    dofs: tuple[int, ...]  # indices into the DoF vector (qpos[7:], qvel[6:])

    @property
    def spherical(self) -> bool:
        return len(self.dofs) == 3


def _joint_groups(m, dof_names, dof_body, dof_axis, path) -> list[JointGroup]:
    """The model's hinges grouped per body: three (x, y, z in order) make a spherical joint, one a revolute."""
    groups: list[JointGroup] = []
    for b in range(1, m.nbody):
        dofs = tuple(int(i) for i in np.flatnonzero(dof_body == b))
        if not dofs:
            continue
        if len(dofs) == 3:
            axes = dof_axis[list(dofs)]
            if not np.allclose(axes, np.eye(3)):
                raise CharacterError(f"{path}: body '{m.body(b).name}' hinges must be x, y, z in order")
        elif len(dofs) != 1:
            raise CharacterError(f"{path}: body '{m.body(b).name}' has {len(dofs)} hinges (need 1 or 3)")
        groups.append(JointGroup(name=group_name([dof_names[i] for i in dofs]), body=m.body(b).name, dofs=dofs))
    return groups


def group_name(hinges: list[str]) -> str:
    """A joint group's name from its body's hinge names: a spherical joint's ``<name>_x/_y/_z`` → ``<name>``,
    a single hinge its own name."""
    return hinges[0][:-2] if len(hinges) == 3 else hinges[0]


@dataclass(frozen=True)
class CharacterSpec:
    """What differs between characters; everything else is read off the MJCF."""

    name: str
    xml: str  # file name inside amprl/character or an absolute path
    key_bodies: tuple[str, ...]  # bodies whose positions enter Φ (end effectors)
    contact_bodies: tuple[str, ...]  # bodies allowed to touch the ground
    foot_bodies: tuple[str, ...]  # bodies whose geoms define "the feet" (lowest point, sliding)
    # a converted DeepMimic character (amprl characters convert): its motion frames' layout, (joint, first
    # column, "quat" | "angle", body, the angle's sign) per joint, and the frame width; empty: humanoid3d's
    # (amprl.motion.deepmimic)
    deepmimic_columns: tuple[tuple[str, int, str, str, int], ...] = ()
    deepmimic_frame_width: int = 0
    # the motion-tracking task's per-joint weights (DeepMimic's DiffWeight), by joint group name, "root" included,
    # and fixed joints (weight 0) too: their count is DeepMimic's joint count, which scales the pose term
    joint_weights: tuple[tuple[str, float], ...] = ()


HUMANOID = CharacterSpec(
    name="humanoid",
    xml="humanoid.xml",
    key_bodies=("right_hand", "left_hand", "right_foot", "left_foot"),
    contact_bodies=("right_foot", "left_foot"),
    foot_bodies=("right_foot", "left_foot"),
    # humanoid3d.txt's DiffWeight (its chest joint is our abdomen; the wrists are fixed joints)
    joint_weights=(("root", 1.0), ("abdomen", 0.5), ("neck", 0.3), ("right_hip", 0.5), ("right_knee", 0.3),
                   ("right_ankle", 0.2), ("right_shoulder", 0.3), ("right_elbow", 0.2), ("right_wrist", 0.0),
                   ("left_hip", 0.5), ("left_knee", 0.3), ("left_ankle", 0.2), ("left_shoulder", 0.3),
                   ("left_elbow", 0.2), ("left_wrist", 0.0)),
)

SPECS = {HUMANOID.name: HUMANOID}


class Character:
    """Read-only description of a character's model (DoF layout, bodies, gains, limits, FK)."""

    def __init__(self, spec: CharacterSpec):
        self.spec = spec
        path = Path(spec.xml)
        if not path.is_absolute():
            path = Path(str(resources.files("amprl.character").joinpath(spec.xml)))
        self.xml_path = path
        self.model = mujoco.MjModel.from_xml_path(str(path))
        m = self.model
        if m.njnt < 1 or m.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
            raise CharacterError(f"{path}: the first joint must be the root free joint")
        hinge_ids = list(range(1, m.njnt))
        for j in hinge_ids:
            if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise CharacterError(f"{path}: joint '{m.joint(j).name}' is not a hinge")
            if np.any(m.jnt_pos[j] != 0):
                raise CharacterError(f"{path}: joint '{m.joint(j).name}' must sit at its body origin")
        self.num_dof = m.nv - 6
        self.dof_names = tuple(m.joint(j).name for j in hinge_ids)
        self.dof_body = np.array([m.jnt_bodyid[j] for j in hinge_ids])
        self.dof_axis = np.array([m.jnt_axis[j] for j in hinge_ids], dtype=np.float64)
        # An unlimited hinge (a converted DeepMimic character's) takes its actuator's range: actions are
        # normalised over it, and it is what joint-limit excess is measured against.
        ctrl = {int(m.actuator_trnid[a, 0]): m.actuator_ctrlrange[a] for a in range(m.nu)}
        ranges = [m.jnt_range[j] if m.jnt_limited[j] else ctrl.get(j, (-np.pi, np.pi)) for j in hinge_ids]
        self.dof_low = np.array([r[0] for r in ranges], dtype=np.float64)
        self.dof_high = np.array([r[1] for r in ranges], dtype=np.float64)
        self.body_names = tuple(m.body(b).name for b in range(1, m.nbody))  # without world

        groups = _joint_groups(m, self.dof_names, self.dof_body, self.dof_axis, path)
        self.joints = tuple(groups)
        self.spherical_dofs = np.array([g.dofs for g in groups if g.spherical], dtype=np.int64)  # [S, 3]
        self.hinge_dofs = np.array([g.dofs[0] for g in groups if not g.spherical], dtype=np.int64)  # [H]

        self._read_actuators(path)

        self.key_body_ids = self._body_ids(spec.key_bodies)
        self.contact_body_ids = self._body_ids(spec.contact_bodies)
        self.foot_body_ids = self._body_ids(spec.foot_bodies)

        # Forward kinematics tables (bodies 1..nbody-1, parents before children).
        self._parent = m.body_parentid.copy()
        self._body_pos = m.body_pos.copy()
        self._body_rot = rot.to_matrix(m.body_quat.copy())  # [nbody, 3, 3]
        self._sph_body = self.dof_body[self.spherical_dofs[:, 0]]  # (also the torch twin's, amprl.env.device_library)
        self._hinge_body = self.dof_body[self.hinge_dofs]
        self._tree = KinematicTree.from_model(m, self.spherical_dofs, self.hinge_dofs)
        geoms = np.flatnonzero(m.geom_bodyid > 0)
        self._geom_body = m.geom_bodyid[geoms]
        self._geom_pos = m.geom_pos[geoms].copy()
        self._geom_mat = rot.to_matrix(m.geom_quat[geoms].copy())
        self._geom_size = m.geom_size[geoms].copy()
        self._geom_type = m.geom_type[geoms].copy()

    def _read_actuators(self, path: Path) -> None:
        """Each actuator's DoF (the actuator order is not assumed), and the PD gains and torque limits per DoF."""
        m = self.model
        act_dof = np.full(m.nu, -1)
        for a in range(m.nu):
            j = m.actuator_trnid[a, 0]
            act_dof[a] = j - 1
        if sorted(act_dof.tolist()) != list(range(self.num_dof)):
            raise CharacterError(f"{path}: need exactly one actuator per hinge DoF")
        self.actuator_dof = act_dof
        self.kp = np.zeros(self.num_dof)
        self.kd = np.zeros(self.num_dof)
        self.torque_limit = np.zeros(self.num_dof)
        self.kp[act_dof] = m.actuator_gainprm[:, 0]
        self.kd[act_dof] = -m.actuator_biasprm[:, 2]
        self.torque_limit[act_dof] = m.actuator_forcerange[:, 1]

    def _body_ids(self, names) -> np.ndarray:
        ids = []
        for n in names:
            b = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, n)
            if b < 0:
                raise CharacterError(f"{self.xml_path}: no body named '{n}' (bodies: {', '.join(self.body_names)})")
            ids.append(b)
        return np.array(ids, dtype=np.int64)

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    def body_id(self, name: str) -> int:
        return int(self._body_ids([name])[0])

    def forward_kinematics(self, root_pos, root_quat, dof_pos):
        """World position and orientation of every body (world body included at index 0).

        root_pos ``[..., 3]``, root_quat ``[..., 4]`` (w, x, y, z), dof_pos ``[..., num_dof]`` →
        ``(xpos [..., nbody, 3], xmat [..., nbody, 3, 3])``, equal to MuJoCo's ``mj_kinematics``; views of
        :class:`~amprl.character.kinematics.KinematicTree`'s batch-last arrays."""
        batch = np.shape(root_pos)[:-1]
        xpos, xmat = self._solve(root_pos, root_quat, dof_pos)
        return (np.moveaxis(xpos, -1, 0).reshape(batch + xpos.shape[:-1]),
                np.moveaxis(xmat, -1, 0).reshape(batch + xmat.shape[:-1]))

    def body_positions(self, root_pos, root_quat, dof_pos, bodies) -> np.ndarray:
        """World positions ``[..., len(bodies), 3]`` of ``bodies`` (ids), e.g. the key bodies of Φ."""
        batch = np.shape(root_pos)[:-1]
        xpos, _ = self._solve(root_pos, root_quat, dof_pos)
        return np.ascontiguousarray(np.moveaxis(xpos[bodies], -1, 0)).reshape(batch + (len(bodies), 3))

    def _solve(self, root_pos, root_quat, dof_pos):
        flat = (np.reshape(root_pos, (-1, 3)), np.reshape(root_quat, (-1, 4)), np.reshape(dof_pos, (-1, self.num_dof)))
        return self._tree.solve(*flat)

    def neutral_qpos(self) -> np.ndarray:
        """Standing pose: all DoFs at 0 (clamped into range), feet on the floor."""
        qpos = np.zeros(self.nq)
        qpos[3] = 1.0
        qpos[7:] = np.clip(0.0, self.dof_low, self.dof_high)
        qpos[2] = -self.lowest_point(qpos[None])[0]
        return qpos

    def lowest_point(self, qpos: np.ndarray, bodies=None) -> np.ndarray:
        """Lowest z over the geoms of ``bodies`` (default: the feet) for each pose ``[T, nq]`` → ``[T]``.

        Uses MuJoCo geometry (boxes by their corners, spheres and capsules by radius)."""
        bodies = self.foot_body_ids if bodies is None else bodies
        return self.geom_lowest_z(qpos, bodies).min(axis=-1)

    def geom_lowest_z(self, qpos: np.ndarray, bodies) -> np.ndarray:
        """Per body in ``bodies``: the lowest z of its geoms, for each pose ``[T, nq]`` → ``[T, len(bodies)]``."""
        low = self.geoms_lowest_z(np.atleast_2d(qpos))  # [T, G]
        return np.stack([low[:, self._geom_body == b].min(axis=1) for b in bodies], axis=1)

    def geoms_lowest_z(self, qpos: np.ndarray) -> np.ndarray:
        """Lowest world z of every character geom for poses ``[..., nq]`` → ``[..., G]`` (vectorised FK;
        boxes by their corners, spheres and capsules by radius, other shapes by their centre)."""
        xpos, xmat = self.forward_kinematics(qpos[..., 0:3], qpos[..., 3:7], qpos[..., 7 : 7 + self.num_dof])
        b = self._geom_body
        gz = xpos[..., b, 2] + np.einsum("...gj,gj->...g", xmat[..., b, 2, :], self._geom_pos)
        zrow = np.einsum("...gj,gjk->...gk", xmat[..., b, 2, :], self._geom_mat)  # world-z row of each geom frame
        size = self._geom_size
        t = self._geom_type
        low = gz.copy()
        sphere, capsule, box = t == mujoco.mjtGeom.mjGEOM_SPHERE, t == mujoco.mjtGeom.mjGEOM_CAPSULE, t == mujoco.mjtGeom.mjGEOM_BOX
        low[..., sphere] -= size[sphere, 0]
        low[..., capsule] -= np.abs(zrow[..., capsule, 2]) * size[capsule, 1] + size[capsule, 0]
        low[..., box] -= np.einsum("...gi,gi->...g", np.abs(zrow[..., box, :]), size[box])
        return low


def spec_from_mapping(xml: str | Path) -> CharacterSpec:
    """The spec of an MJCF with a mapping file beside it (``amprl characters convert`` writes both; a user's own
    MJCF takes one written by hand: :mod:`amprl.character.mapping`), checked against the model: key bodies are
    its end effectors, feet the bodies not listed as fall-contact bodies."""
    from amprl.character.mapping import check_against_model, read_mapping

    xml = Path(xml).resolve()
    m = read_mapping(xml)
    try:
        model = mujoco.MjModel.from_xml_path(str(xml))
    except ValueError as e:
        raise CharacterError(f"{xml}: MuJoCo cannot load it: {str(e).splitlines()[0]}") from None
    check_against_model(m, model, xml)
    bodies = [m.root.body, *(j.model_body for j in m.joints)]
    feet = tuple(b for b in bodies if b not in set(m.fall_contact_bodies))
    columns = tuple((j.name, j.columns[0], "quat" if j.type == "spherical" else "angle", j.model_body,
                     1 if j.type == "spherical" else j.sign) for j in m.joints if j.columns)
    weighted = m.root.diff_weight is not None and all(j.diff_weight is not None for j in m.joints)
    weights = (("root", m.root.diff_weight), *((_group_name(model, j.model_body, j.name), j.diff_weight)
                                                for j in m.joints)) if weighted else ()
    return CharacterSpec(name=xml.stem, xml=str(xml), key_bodies=tuple(m.end_effectors), contact_bodies=feet,
                         foot_bodies=feet, deepmimic_columns=columns, deepmimic_frame_width=m.frame_size,
                         joint_weights=weights)


def _group_name(model, body: str, default: str) -> str:
    """The name :class:`Character` gives the joint group of ``body`` (:func:`group_name`); ``default`` for a body
    without hinges (a fixed joint)."""
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    names = [model.joint(j).name for j in range(1, model.njnt) if model.jnt_bodyid[j] == b]
    return group_name(names) if names else default


@functools.lru_cache(maxsize=None)
def load_character(name: str = "humanoid") -> Character:
    """The named character (``humanoid``, or an upstream one such as ``deepmimic:dog3d``: fetched and converted in
    the cache, :mod:`amprl.character.named`), or an MJCF written by ``amprl characters convert`` (its path);
    cached, read-only."""
    from amprl.character.named import is_named, named_character_xml

    if name in SPECS:
        return Character(SPECS[name])
    if is_named(name):
        return Character(spec_from_mapping(named_character_xml(name)))
    if name.endswith(".xml") and Path(name).is_file():
        return Character(spec_from_mapping(name))
    raise CharacterError(f"unknown character '{name}' (known: {', '.join(SPECS)}, deepmimic:dog3d; or the path of an "
                         "MJCF written by amprl characters convert)")
