"""The mapping file beside a character's MJCF (``<stem>.mapping.json``): how a DeepMimic-format motion frame
feeds the model's joints, and which bodies are end effectors and which may not touch the ground.

``amprl characters convert`` writes one for a DeepMimic character file; a user with an MJCF of their own writes
it by hand (docs/characters.md, "Your own character"). It is read here into :class:`Mapping` (pydantic: a
missing or mistyped field is one line naming it) and checked against the model it sits beside
(:func:`check_against_model`): every frame column belongs to exactly one joint, every joint names a body of the
model with the hinges its type needs, every hinged body of the model is fed. Each failure is a
:class:`~amprl.errors.CharacterError` of one line that names the joint, body or column.

A frame is DeepMimic's: column 0 the duration, 1–3 the root position, 4–7 the root quaternion (w, x, y, z), then
per joint a quaternion (``spherical``: the body's rotation in its parent, DeepMimic's axes), one angle
(``revolute``: about DeepMimic's local +z, MuJoCo's −y, so ``sign`` −1 turns the body by −θ about the model's +y)
or nothing (``fixed``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from amprl.errors import CharacterError

FORMAT = "amprl-deepmimic-mapping"
ROOT_POSITION = [1, 2, 3]  # a DeepMimic frame's root columns (amprl/motion/deepmimic.py reads them there)
ROOT_QUATERNION = [4, 5, 6, 7]
COLUMNS_PER_TYPE = {"spherical": 4, "revolute": 1, "fixed": 0}
HINGES_PER_TYPE = {"spherical": 3, "revolute": 1, "fixed": 0}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MappedRoot(_Strict):
    body: str = Field(description="the model's root body (the one with the free joint)")
    position_columns: list[int] = Field(default_factory=lambda: list(ROOT_POSITION))
    quaternion_columns: list[int] = Field(default_factory=lambda: list(ROOT_QUATERNION))
    diff_weight: float | None = Field(None, ge=0, description="the tracking task's weight of the root")
    attach_offset_left_out: list[float] | None = Field(None, description="convert: the root's attach point, not "
                                                       "applied (informational)")


class MappedJoint(_Strict):
    name: str = Field(description="the clip's joint name (also the body it moves unless `body` is given)")
    type: Literal["spherical", "revolute", "fixed"]
    columns: list[int] = Field(description="its frame columns: 4 (spherical), 1 (revolute) or none (fixed)")
    body: str | None = Field(None, description="the model's body this joint turns (default: `name`)")
    hinges: list[str] | None = Field(None, description="the model's hinge names on that body, in order (checked)")
    sign: Literal[-1, 1] = Field(-1, description="revolute: the body turns by sign × angle about the model's +y")
    diff_weight: float | None = Field(None, ge=0, description="the tracking task's weight of this joint")

    @property
    def model_body(self) -> str:
        return self.body or self.name


class Mapping(_Strict):
    format: Literal["amprl-deepmimic-mapping"]
    version: Literal[1] = 1
    character_file: str | None = Field(None, description="convert: the DeepMimic file it came from (informational)")
    axis_change: str | None = Field(None, description="convert: the axis convention (informational)")
    frame_size: int = Field(gt=8, description="numbers per frame, the duration included")
    root: MappedRoot
    joints: list[MappedJoint]
    end_effectors: list[str] = Field(description="bodies whose positions enter Φ (the key bodies)")
    fall_contact_bodies: list[str] = Field(description="bodies whose ground contact ends an episode; the rest "
                                           "are the feet")


def mapping_path(xml: str | Path) -> Path:
    xml = Path(xml)
    return xml.with_name(xml.stem + ".mapping.json")


def read_mapping(xml: str | Path) -> Mapping:
    """The mapping file beside ``xml``, parsed and its frame layout checked (not yet against the model)."""
    side = mapping_path(xml)
    try:
        doc = json.loads(side.read_text())
    except OSError:
        raise CharacterError(f"{xml}: no mapping file {side.name} beside it (write both with amprl characters "
                             "convert, or by hand: docs/characters.md)") from None
    except json.JSONDecodeError as e:
        raise CharacterError(f"{side}: not valid JSON ({e.msg} at line {e.lineno})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise CharacterError(f"{side}: not an amprl character mapping (format {got!r}, expected {FORMAT!r})")
    try:
        m = Mapping.model_validate(doc)
    except ValidationError as e:
        err = e.errors()[0]
        where = ".".join(str(p) for p in err["loc"])
        raise CharacterError(f"{side}: {where}: {err['msg']}") from None
    _check_layout(m, side)
    return m


def _check_layout(m: Mapping, side: Path) -> None:
    """Every column of a frame after the root's belongs to exactly one joint, in the count its type needs."""
    if m.root.position_columns != ROOT_POSITION or m.root.quaternion_columns != ROOT_QUATERNION:
        raise CharacterError(f"{side}: root: a DeepMimic frame has the root position in columns 1-3 and its "
                             f"quaternion in 4-7, got {m.root.position_columns} and {m.root.quaternion_columns}")
    owner: dict[int, str] = {c: "the root" for c in ROOT_POSITION + ROOT_QUATERNION}
    names: set[str] = set()
    for j in m.joints:
        if j.name in names:
            raise CharacterError(f"{side}: joint '{j.name}' is listed twice")
        names.add(j.name)
        need = COLUMNS_PER_TYPE[j.type]
        if len(j.columns) != need:
            raise CharacterError(f"{side}: joint '{j.name}' is {j.type}, which takes {need} frame column(s), "
                                 f"got {len(j.columns)} ({j.columns})")
        if j.columns and j.columns != list(range(j.columns[0], j.columns[0] + need)):
            raise CharacterError(f"{side}: joint '{j.name}': its columns must be consecutive, got {j.columns}")
        for c in j.columns:
            if not 0 < c < m.frame_size:
                raise CharacterError(f"{side}: joint '{j.name}': column {c} is outside a frame of {m.frame_size} "
                                     "numbers (frame_size)")
            if c in owner:
                raise CharacterError(f"{side}: column {c} belongs to both {owner[c]} and joint '{j.name}'")
            owner[c] = f"joint '{j.name}'"
    if unfed := [c for c in range(1, m.frame_size) if c not in owner]:
        raise CharacterError(f"{side}: frame_size is {m.frame_size}, but columns {_spans(unfed)} belong to no "
                             f"joint (the joints' DoF do not match the frame layout)")


def _spans(cols: list[int]) -> str:
    out, start = [], cols[0]
    for a, b in zip(cols, cols[1:] + [None]):
        if b != a + 1:
            out.append(str(start) if start == a else f"{start}-{a}")
            start = b
    return ", ".join(out)


def check_against_model(m: Mapping, model: mujoco.MjModel, xml: str | Path) -> None:
    """The mapping and the MJCF describe one body: joints name bodies with the right hinges, nothing unfed."""
    side = mapping_path(xml).name
    bodies = {model.body(b).name: b for b in range(1, model.nbody)}

    def body_id(name: str, role: str) -> int:
        if name not in bodies:
            raise CharacterError(f"{side}: {role} '{name}' is not a body of {Path(xml).name} (bodies: "
                                 f"{', '.join(bodies)})")
        return bodies[name]

    root = body_id(m.root.body, "root body")
    if model.njnt < 1 or model.jnt_bodyid[0] != root or model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
        raise CharacterError(f"{side}: root body '{m.root.body}' does not carry the model's free joint")
    hinges = {b: [j for j in range(1, model.njnt) if model.jnt_bodyid[j] == b] for b in bodies.values()}
    fed: set[int] = set()
    for j in m.joints:
        b = body_id(j.model_body, f"joint '{j.name}' moves body")
        have, need = hinges[b], HINGES_PER_TYPE[j.type]
        if len(have) != need:
            raise CharacterError(f"{side}: joint '{j.name}' is {j.type} ({need} hinge(s)), but body "
                                 f"'{j.model_body}' has {len(have)} in the model")
        names = [model.joint(h).name for h in have]
        if j.hinges is not None and j.hinges != names:
            raise CharacterError(f"{side}: joint '{j.name}' lists hinges {j.hinges}, body '{j.model_body}' has "
                                 f"{names}")
        if j.type == "revolute" and abs(abs(float(model.jnt_axis[have[0]][1])) - 1.0) > 1e-6:
            raise CharacterError(f"{side}: revolute joint '{j.name}' turns about DeepMimic's local z, the model's "
                                 f"y, but hinge '{names[0]}' is about {np.round(model.jnt_axis[have[0]], 3).tolist()}")
        fed.add(b)
    if unfed := [n for n, b in bodies.items() if hinges[b] and b not in fed]:
        raise CharacterError(f"{side}: body '{unfed[0]}' has hinges the mapping's joints do not feed "
                             f"({len(unfed)} such bodies: {', '.join(unfed)})")
    for name in m.end_effectors:
        body_id(name, "end effector")
    for name in m.fall_contact_bodies:
        body_id(name, "fall-contact body")
