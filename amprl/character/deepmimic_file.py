"""DeepMimic character files as MuJoCo models (``amprl characters convert``).

A DeepMimic character file (JSON: ``Skeleton.Joints`` and ``BodyDefs``, read as DeepMimic's
``DeepMimicCore/anim/KinTree.cpp`` reads it) and its PD controller file (``PDControllers``: ``Kp``, ``Kd``
per joint) become an MJCF and a mapping file (JSON) that says, for every joint of the character, which
columns of a motion frame hold it and which ``qpos`` entries of the model take it.

The conventions, the same as amprl's hand-written humanoid (shared fixtures README §4):

* axes: DeepMimic is Y-up, MuJoCo Z-up; ``C`` = +90° about x maps (x, y, z) → (x, −z, y), applied to
  every attach point, body frame and root pose; a quaternion (w, x, y, z) becomes (w, x, −z, y);
* a spherical joint is three hinges about the body's x, y, z axes declared in that order, so its
  rotation is R = Rx(a)·Ry(b)·Rz(c) (intrinsic x-y-z Euler angles of the converted quaternion);
* a revolute joint rotates about DeepMimic's local +z, MuJoCo's −y: one hinge about +y whose angle is
  the negated DeepMimic angle (its range negated and swapped); a fixed joint is a body without a joint;
* limits: DeepMimic writes ``LimLow > LimHigh`` for "unlimited"; a spherical joint's per-axis limits are
  mapped through ``C`` (MuJoCo x ← DeepMimic x, y ← −z, z ← y). Unlimited hinges get no joint limit and an
  actuator range of ±180° (amprl normalises actions over the actuator range);
* shapes: spheres (``Param0`` the diameter), capsules along the body's y axis (diameter ``Param0``,
  cylinder length ``Param1``) and boxes (full extents), at their attach frames, with ``Mass`` on the
  geom (MuJoCo derives the inertia from the shape, as Bullet did for DeepMimic);
* actuators: one ``position`` actuator per hinge with kp = ``Kp``, kv = ``Kd`` and the joint's
  ``TorqueLim`` as its force range (DeepMimic limits a spherical joint's torque as a 3-vector; here each
  axis is limited on its own);
* the root joint's attach point is a constant offset of the whole character (the dog's is 50 m along
  DeepMimic's z) and is left out of the model and of the converted root positions.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from amprl import rotations as rot
from amprl.errors import AmprlError

C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # DeepMimic (Y-up) → MuJoCo (Z-up)
JOINT_TYPES = ("none", "spherical", "revolute", "fixed")
PARAM_SIZE = {"spherical": 4, "revolute": 1, "fixed": 0}
ROOT_SIZE = 7  # position (3) + quaternion (4)


class CharacterFileError(AmprlError):
    """A DeepMimic character or controller file that cannot be converted: one line naming the problem."""


@dataclass
class DMJoint:
    id: int
    name: str
    type: str
    parent: int
    attach: np.ndarray  # [3] in the parent joint's frame
    attach_theta: np.ndarray  # [3] Euler angles (DeepMimic's RotateMat: Rz·Ry·Rx)
    low: list[float]
    high: list[float]
    torque_lim: float
    end_effector: bool
    diff_weight: float = 1.0  # DiffWeight: the joint's weight in DeepMimic's imitation reward (amprl.tasks.track)
    offset: int = -1  # first column of this joint in a frame (after the duration column)


@dataclass
class DMBody:
    name: str
    shape: str
    mass: float
    attach: np.ndarray
    attach_theta: np.ndarray
    params: np.ndarray
    rgba: tuple[float, float, float, float]
    fall_contact: bool


@dataclass
class DMCharacter:
    joints: list[DMJoint]
    bodies: list[DMBody]
    gains: dict[str, tuple[float, float]] = field(default_factory=dict)  # joint name → (Kp, Kd)
    source: str = ""

    @property
    def frame_size(self) -> int:
        """Numbers per motion frame, the duration column included."""
        last = self.joints[-1]
        return 1 + last.offset + (ROOT_SIZE if last.parent < 0 else PARAM_SIZE[last.type])

    def children(self, jid: int) -> list[DMJoint]:
        return [j for j in self.joints if j.parent == jid]


def _number(entry: dict, key: str, where: str, default=None) -> float:
    value = entry.get(key, default)
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise CharacterFileError(f"{where}: {key} must be a number, got {value!r}")
    return float(value)


def _load_json(path: Path, what: str) -> dict:
    try:
        data = json.loads(Path(path).read_text())
    except OSError as e:
        raise CharacterFileError(f"{path}: cannot read the {what} ({e.strerror})") from None
    except json.JSONDecodeError as e:
        raise CharacterFileError(f"{path}: the {what} is not valid JSON ({e.msg}, line {e.lineno})") from None
    if not isinstance(data, dict):
        raise CharacterFileError(f"{path}: the {what} must be a JSON object")
    return data


def load_character_file(path: str | Path, controller: str | Path | None = None) -> DMCharacter:
    """Read a DeepMimic character file (and its PD controller file); one-line errors name the culprit."""
    path = Path(path)
    data = _load_json(path, "character file")
    raw = (data.get("Skeleton") or {}).get("Joints")
    if not isinstance(raw, list) or not raw:
        raise CharacterFileError(f"{path}: no Skeleton.Joints list")
    joints: list[DMJoint] = []
    offset = 0
    for k, e in enumerate(raw):
        where = f"{path}: joint {k} ({e.get('Name', '?')})"
        jtype, parent = e.get("Type"), int(_number(e, "Parent", where))
        if jtype not in JOINT_TYPES:
            raise CharacterFileError(f"{where}: joint type {jtype!r} is not one of {', '.join(JOINT_TYPES)}")
        if int(_number(e, "ID", where)) != k:
            raise CharacterFileError(f"{where}: IDs must be 0, 1, 2, … in order")
        if (parent < 0) != (k == 0) or parent >= k:
            raise CharacterFileError(f"{where}: parent {parent} must be an earlier joint (and -1 only for the root)")
        if k == 0 and jtype != "none":
            raise CharacterFileError(f"{where}: the root must have type none (a 7-number root), got {jtype!r}")
        n = 3 if jtype == "spherical" else 1
        j = DMJoint(k, str(e.get("Name", f"joint{k}")), jtype, parent,
                    np.array([_number(e, f"Attach{a}", where) for a in "XYZ"]),
                    np.array([_number(e, f"AttachTheta{a}", where, 0) for a in "XYZ"]),
                    [_number(e, f"LimLow{i}", where, 1) for i in range(n)],
                    [_number(e, f"LimHigh{i}", where, 0) for i in range(n)],
                    _number(e, "TorqueLim", where, 0), bool(e.get("IsEndEffector", 0)),
                    _number(e, "DiffWeight", where, 1), offset)
        offset += ROOT_SIZE if k == 0 else PARAM_SIZE[jtype]
        joints.append(j)
    if len({j.name for j in joints}) != len(joints):
        raise CharacterFileError(f"{path}: joint names must be unique")
    defs = data.get("BodyDefs")
    if not isinstance(defs, list) or len(defs) != len(joints):
        raise CharacterFileError(f"{path}: BodyDefs must hold one body per joint ({len(joints)})")
    bodies = []
    for k, b in enumerate(defs):
        where = f"{path}: body {k} ({b.get('Name', '?')})"
        if b.get("Shape") not in ("sphere", "capsule", "box"):
            raise CharacterFileError(f"{where}: shape {b.get('Shape')!r} is not sphere, capsule or box")
        mass = _number(b, "Mass", where)
        if mass <= 0:
            raise CharacterFileError(f"{where}: Mass must be positive, got {mass}")
        bodies.append(DMBody(str(b.get("Name", joints[k].name)), b["Shape"], mass,
                             np.array([_number(b, f"Attach{a}", where) for a in "XYZ"]),
                             np.array([_number(b, f"AttachTheta{a}", where, 0) for a in "XYZ"]),
                             np.array([_number(b, f"Param{i}", where, 0) for i in range(3)]),
                             tuple(_number(b, f"Color{c}", where, 0.6) for c in "RGBA"),
                             bool(b.get("EnableFallContact", 1))))
    char = DMCharacter(joints, bodies, source=str(path))
    if controller is not None:
        char.gains = load_gains(controller, char)
    return char


def load_gains(path: str | Path, char: DMCharacter) -> dict[str, tuple[float, float]]:
    data = _load_json(Path(path), "controller file")
    pds = data.get("PDControllers")
    if not isinstance(pds, list):
        raise CharacterFileError(f"{path}: no PDControllers list")
    names = {j.name for j in char.joints}
    gains = {}
    for k, e in enumerate(pds):
        name = e.get("Name")
        if name not in names:
            raise CharacterFileError(f"{path}: PD controller {k} names joint {name!r}, which the character lacks")
        gains[name] = (_number(e, "Kp", f"{path}: {name}"), _number(e, "Kd", f"{path}: {name}"))
    return gains


# ------------------------------------------------------------------------------------------ rotations
def euler_matrix(theta: np.ndarray) -> np.ndarray:
    """DeepMimic's ``cMathUtil::RotateMat(euler)``: Rz(z)·Ry(y)·Rx(x)."""
    x, y, z = (rot.axis_angle_to_matrix(np.eye(3)[i], theta[i]) for i in range(3))
    return z @ y @ x


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a (w, x, y, z) quaternion, normalised first (:func:`amprl.rotations.to_matrix`)."""
    return rot.to_matrix(rot.normalize(np.asarray(q, dtype=float)))


def matrix_quat(r: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r, dtype=float).reshape(9))
    return q


def xyz_euler(r: np.ndarray) -> np.ndarray:
    """(a, b, c) with R = Rx(a)·Ry(b)·Rz(c) (shared fixtures README §4.3)."""
    return np.array([np.arctan2(-r[1, 2], r[2, 2]), np.arcsin(np.clip(r[0, 2], -1, 1)), np.arctan2(-r[0, 1], r[0, 0])])
