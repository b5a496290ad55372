"""Loader for DeepMimic ``humanoid3d`` motion files (JSON with 44-number frames).

Conventions converted here (fixtures README §1.2, §4): DeepMimic is Y-up with the right side at +z;
ours is Z-up with the right side at -y. The axis change C (+90° about x) maps a position
(x, y, z) → (x, -z, y) and any quaternion (w, x, y, z) → (w, x, -z, y). Revolute joints turn about
DeepMimic's local +z, which is our -y, so their angle becomes a rotation of -θ about our +y.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from amprl.errors import MotionFormatError
from amprl.motion.raw import LOOP_MODES, RawClip, check_finite, normalize_quats, times_from_durations

FRAME_WIDTH = 44

# (DeepMimic joint, first column, kind, our child body, sign). Column 0 is the frame duration; an angle θ turns
# the body by sign·θ about our +y (DeepMimic's local +z is our −y: sign −1).
COLUMNS = (
    ("chest", 8, "quat", "torso", 1),
    ("neck", 12, "quat", "head", 1),
    ("right_hip", 16, "quat", "right_thigh", 1),
    ("right_knee", 20, "angle", "right_shin", -1),
    ("right_ankle", 21, "quat", "right_foot", 1),
    ("right_shoulder", 25, "quat", "right_upper_arm", 1),
    ("right_elbow", 29, "angle", "right_lower_arm", -1),
    ("left_hip", 30, "quat", "left_thigh", 1),
    ("left_knee", 34, "angle", "left_shin", -1),
    ("left_ankle", 35, "quat", "left_foot", 1),
    ("left_shoulder", 39, "quat", "left_upper_arm", 1),
    ("left_elbow", 43, "angle", "left_lower_arm", -1),
)


def convert_quat(q: np.ndarray) -> np.ndarray:
    """DeepMimic (Y-up) quaternion (w, x, y, z) → ours (Z-up): (w, x, -z, y)."""
    return np.stack([q[..., 0], q[..., 1], -q[..., 3], q[..., 2]], axis=-1)


def convert_pos(p: np.ndarray) -> np.ndarray:
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def load_deepmimic(path: str | Path, columns=COLUMNS, width: int = FRAME_WIDTH, skeleton: str = "humanoid3d") -> RawClip:
    """A DeepMimic motion file as a :class:`RawClip`. ``columns`` (joint, first column, ``quat`` | ``angle``, the
    model's body, the angle's sign) and ``width`` describe the frame layout: humanoid3d's by default, a converted character's from
    its mapping file (:func:`amprl.character.character.spec_from_mapping`)."""
    path = Path(path)
    text = path.read_text(encoding="utf-8", errors="replace")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        hint = " (the file looks truncated)" if e.pos >= len(text.rstrip()) - 1 else ""
        raise MotionFormatError(path, f"not valid JSON: {e.msg} at line {e.lineno} column {e.colno}{hint}") from None
    if not isinstance(doc, dict) or "Frames" not in doc:
        raise MotionFormatError(path, "not a DeepMimic motion: expected a JSON object with a 'Frames' list")
    loop = doc.get("Loop", "wrap")
    if loop not in LOOP_MODES:
        raise MotionFormatError(path, f"'Loop' must be one of {LOOP_MODES}, got {loop!r}", field="Loop")
    frames = doc["Frames"]
    if not isinstance(frames, list) or len(frames) < 2:
        raise MotionFormatError(path, "'Frames' must be a list of at least 2 frames", field="Frames")
    for i, f in enumerate(frames):
        if not isinstance(f, list) or len(f) != width:
            n = len(f) if isinstance(f, list) else type(f).__name__
            raise MotionFormatError(
                path, f"has {n} numbers, expected {width} (duration + {width - 1} pose values of {skeleton})", frame=i
            )
        for c, v in enumerate(f):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise MotionFormatError(path, f"column {c} is {v!r}, not a number", frame=i)
    data = np.asarray(frames, dtype=np.float64)
    for name, cols in (("duration", slice(0, 1)), ("root position", slice(1, 4)), ("root rotation", slice(4, 8))):
        check_finite(path, name, data[:, cols])
    for joint, c, kind, *_ in columns:
        check_finite(path, joint, data[:, c : c + (4 if kind == "quat" else 1)])

    times = times_from_durations(path, data[:, 0])
    root_pos = convert_pos(data[:, 1:4])
    root_quat = convert_quat(normalize_quats(path, "root rotation", data[:, 4:8]))
    local: dict[str, np.ndarray] = {}
    for joint, c, kind, body, sign in columns:
        if kind == "quat":
            local[body] = convert_quat(normalize_quats(path, joint, data[:, c : c + 4]))
        else:
            theta = sign * data[:, c]  # about our +y
            local[body] = np.stack([np.cos(theta / 2), 0 * theta, np.sin(theta / 2), 0 * theta], axis=-1)
    meta = {"source_format": "deepmimic", "frames": len(frames), "fps": (len(frames) - 1) / times[-1]}
    if not math.isfinite(meta["fps"]):
        raise MotionFormatError(path, "clip has zero length")
    return RawClip(path=path, times=times, root_pos=root_pos, root_quat=root_quat, local_quat=local, loop=loop, meta=meta)
