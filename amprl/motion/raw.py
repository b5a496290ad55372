"""The loaders' common output: a clip as root motion plus local joint rotations, in our frame.

Every loader converts its file's conventions (axes, quaternion order, joint order, signs) into a
:class:`RawClip`: Z-up, facing +x, right side -y, quaternions (w, x, y, z), each joint's rotation
relative to its parent body and keyed by the *child body name of our character*. Retargeting
(:mod:`amprl.motion.retarget`) turns that into our character's qpos.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from amprl.errors import MotionFormatError

LOOP_MODES = ("wrap", "none")


@dataclass
class RawClip:
    path: Path
    times: np.ndarray  # [T] seconds, strictly increasing, times[0] == 0
    root_pos: np.ndarray  # [T, 3] world, m
    root_quat: np.ndarray  # [T, 4] world (w, x, y, z), unit
    local_quat: dict[str, np.ndarray]  # child body name -> [T, 4] rotation relative to its parent
    loop: str  # "wrap" or "none"
    meta: dict = field(default_factory=dict)


def check_finite(path, name: str, arr: np.ndarray, frame_axis: int = 0) -> None:
    """Raise naming the first frame whose ``name`` values are NaN or infinite."""
    bad = ~np.isfinite(arr)
    if bad.any():
        frame = int(np.argwhere(bad)[0][frame_axis])
        raise MotionFormatError(path, "value is NaN or infinite", frame=frame, field=name)


def normalize_quats(path, name: str, q: np.ndarray, *, min_norm: float = 1e-6) -> np.ndarray:
    """Normalise ``[T, 4]`` quaternions; zero-length ones are an error naming the frame."""
    check_finite(path, name, q)
    norms = np.linalg.norm(q, axis=-1)
    if (norms < min_norm).any():
        frame = int(np.flatnonzero(norms < min_norm)[0])
        raise MotionFormatError(path, f"quaternion has zero length ({norms[frame]:.3g})", frame=frame, field=name)
    return q / norms[:, None]


def times_from_durations(path, durations: np.ndarray) -> np.ndarray:
    """Frame times from per-frame durations (the last frame's duration is unused)."""
    d = np.asarray(durations[:-1], dtype=np.float64)
    if (d <= 0).any():
        frame = int(np.flatnonzero(d <= 0)[0])
        raise MotionFormatError(path, f"frame duration must be > 0 s, got {d[frame]}", frame=frame, field="duration")
    return np.concatenate([[0.0], np.cumsum(d)])
