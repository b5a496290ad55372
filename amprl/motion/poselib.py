"""Loader for IsaacGymEnvs / poselib ``SkeletonMotion`` ``.npy`` files — without running arbitrary pickle.

Such a file is a ``.npy`` whose single object element is a pickled ``OrderedDict`` of arrays
(fixtures README §2.3). ``np.load(allow_pickle=True)`` would execute whatever the pickle names,
so we read the ``.npy`` header ourselves and unpickle the payload with :class:`SafeUnpickler`,
which admits only the globals a plain array-and-dict payload needs; anything else is refused with
:class:`~amprl.errors.UnsafePickleError` before it is imported.

The file is already Z-up with our body names; quaternions are (x, y, z, w) and are reordered.
"""

from __future__ import annotations

import collections
import io
import pickle
from pathlib import Path

import numpy as np

from amprl.errors import MotionFormatError, UnsafePickleError
from amprl.motion.raw import RawClip, check_finite, normalize_quats

def _numpy_multiarray():
    try:
        from numpy._core import multiarray  # numpy >= 2
    except ImportError:  # pragma: no cover - numpy 1.x
        from numpy.core import multiarray
    return multiarray


_ma = _numpy_multiarray()
# The only globals a pickled dict of numpy arrays needs. numpy 1.x pickles say "numpy.core".
_ALLOWED_GLOBALS = {
    ("collections", "OrderedDict"): collections.OrderedDict,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
}
for _mod in ("numpy.core.multiarray", "numpy._core.multiarray"):
    _ALLOWED_GLOBALS[(_mod, "_reconstruct")] = _ma._reconstruct
    _ALLOWED_GLOBALS[(_mod, "scalar")] = _ma.scalar


class SafeUnpickler(pickle.Unpickler):
    """Unpickles only OrderedDict and numpy array/dtype/scalar reconstruction."""

    def __init__(self, file, path):
        super().__init__(file)
        self._path = path

    def find_class(self, module, name):
        try:
            return _ALLOWED_GLOBALS[(module, name)]
        except KeyError:
            raise UnsafePickleError(
                self._path,
                f"the pickle asks for '{module}.{name}'; only plain arrays and dicts are allowed, so it was "
                "refused without importing it. Convert trusted files with a tool you trust, or use .npz",
            ) from None


def safe_load_npy_object(path: Path):
    """The object stored in a pickled 0-d ``.npy`` file, read with :class:`SafeUnpickler`."""
    with open(path, "rb") as f:
        try:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _fortran, dtype = np.lib.format.read_array_header_1_0(f)
            else:
                shape, _fortran, dtype = np.lib.format.read_array_header_2_0(f)
        except ValueError as e:
            raise MotionFormatError(path, f"not a NumPy .npy file: {e}") from None
        if not dtype.hasobject:
            raise MotionFormatError(path, f"expected a pickled SkeletonMotion, found a plain {dtype} array of shape {shape}")
        try:
            obj = SafeUnpickler(io.BufferedReader(f), path).load()
        except UnsafePickleError:
            raise
        except Exception as e:  # truncated or corrupt pickle stream
            raise MotionFormatError(path, f"corrupt or truncated pickle payload: {e}") from None
    if isinstance(obj, np.ndarray) and obj.dtype.hasobject and obj.size == 1:
        obj = obj.reshape(()).item()
    return obj


def _arr(path, d, *keys):
    cur = d
    name = ".".join(keys)
    for k in keys:
        if not isinstance(cur, dict) or k not in cur:
            raise MotionFormatError(path, "missing from the SkeletonMotion dict", field=name)
        cur = cur[k]
    if isinstance(cur, dict) and "arr" in cur:
        cur = cur["arr"]
    try:
        return np.asarray(cur)
    except Exception:
        raise MotionFormatError(path, "is not an array", field=name) from None


def load_poselib(path: str | Path, body_names: tuple[str, ...]) -> RawClip:
    """Read a SkeletonMotion ``.npy``; ``body_names`` are our character's bodies (root first)."""
    path = Path(path)
    d = safe_load_npy_object(path)
    if not isinstance(d, dict):
        raise MotionFormatError(path, f"expected a pickled dict (SkeletonMotion), found {type(d).__name__}")
    rotation = _arr(path, d, "rotation").astype(np.float64)
    root_translation = _arr(path, d, "root_translation").astype(np.float64)
    names = [str(n) for n in d.get("skeleton_tree", {}).get("node_names", [])]
    if not names:
        raise MotionFormatError(path, "missing", field="skeleton_tree.node_names")
    unknown = [n for n in names if n not in body_names]
    if unknown:
        raise MotionFormatError(
            path, f"unknown body names {unknown}; this character has {list(body_names)}", field="skeleton_tree.node_names"
        )
    missing = [n for n in body_names if n not in names]
    if missing:
        raise MotionFormatError(path, f"bodies {missing} of the character are not in the file", field="skeleton_tree.node_names")
    if names[0] != body_names[0]:
        raise MotionFormatError(path, f"the root must be '{body_names[0]}', got '{names[0]}'", field="skeleton_tree.node_names")
    T = rotation.shape[0] if rotation.ndim == 3 else -1
    if rotation.ndim != 3 or rotation.shape[1:] != (len(names), 4):
        raise MotionFormatError(path, f"shape {rotation.shape}, expected [frames, {len(names)}, 4]", field="rotation")
    if root_translation.shape != (T, 3):
        raise MotionFormatError(path, f"shape {root_translation.shape}, expected [{T}, 3]", field="root_translation")
    if T < 2:
        raise MotionFormatError(path, f"has {T} frames; need at least 2", field="rotation")
    try:
        fps = float(np.asarray(d.get("fps")).reshape(()))
    except Exception:
        raise MotionFormatError(path, f"must be a number, got {d.get('fps')!r}", field="fps") from None
    if not np.isfinite(fps) or fps <= 0:
        raise MotionFormatError(path, f"must be a positive number, got {fps}", field="fps")
    check_finite(path, "root_translation", root_translation)
    local: dict[str, np.ndarray] = {}
    root_quat = None
    for i, n in enumerate(names):
        q = normalize_quats(path, f"rotation[{n}]", rotation[:, i, :])
        q = q[:, [3, 0, 1, 2]]  # (x, y, z, w) -> (w, x, y, z)
        if i == 0:
            root_quat = q
        else:
            local[n] = q
    times = np.arange(T, dtype=np.float64) / fps
    meta = {"source_format": "poselib", "frames": T, "fps": fps}
    # IsaacGymEnvs clamps playback time and never wraps; the file stores no loop mode.
    return RawClip(path=path, times=times, root_pos=root_translation, root_quat=root_quat, local_quat=local, loop="none", meta=meta)
