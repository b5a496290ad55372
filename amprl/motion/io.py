"""Reading and writing motion files: one entry point that picks the loader by content and suffix.

Supported: DeepMimic JSON (``.txt``/``.json``), poselib SkeletonMotion (``.npy``, read without
running pickle code) and our own ``.npz``.

Our ``.npz`` format (version 1), written by ``amprl motions convert``; plain arrays, no pickle:

==============  ===================  =====================================================
key             shape / type         meaning
==============  ===================  =====================================================
format          str                  ``"amprl-motion"``
version         int                  1
character       str                  character name (``humanoid``)
dof_names       [D] str              DoF order of ``qpos[:, 7:]`` (checked on load)
times           [T] float64          frame times in s, from 0, strictly increasing
qpos            [T, nq] float64      MuJoCo qpos of our character
qvel            [T, nv] float64      MuJoCo qvel (root angular velocity in the root frame)
loop            str                  ``"wrap"`` or ``"none"``
name, source    str                  clip name and the file it came from
==============  ===================  =====================================================
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from amprl.character import Character, load_character
from amprl.errors import MotionFormatError
from amprl.motion.deepmimic import FRAME_WIDTH, load_deepmimic
from amprl.motion.motion import Motion
from amprl.motion.poselib import load_poselib
from amprl.motion.raw import LOOP_MODES, check_finite

NPZ_FORMAT = "amprl-motion"
NPZ_VERSION = 1
SUFFIXES = (".txt", ".json", ".npy", ".npz")


def load_motion(path: str | Path, character: Character | None = None) -> Motion:
    """Load any supported motion file onto ``character`` (default: the humanoid)."""
    character = character or load_character()
    path = Path(path)
    if not path.exists():
        raise MotionFormatError(path, "no such file")
    if path.is_dir():
        raise MotionFormatError(path, "is a folder; pass a motion file (or use load_motions for folders)")
    suffix = path.suffix.lower()
    if suffix in (".txt", ".json"):
        spec = character.spec
        if spec.deepmimic_columns:  # a converted DeepMimic character: its own frame layout
            raw = load_deepmimic(path, spec.deepmimic_columns, spec.deepmimic_frame_width, spec.name)
            return Motion.from_raw(raw, character)
        _reject_other_skeletons(path)
        return Motion.from_raw(load_deepmimic(path), character)
    if suffix == ".npy":
        return Motion.from_raw(load_poselib(path, character.body_names), character)
    if suffix == ".npz":
        return load_npz(path, character)
    raise MotionFormatError(path, f"unsupported file type '{path.suffix}'; supported: {', '.join(SUFFIXES)}")


def _reject_other_skeletons(path: Path) -> None:
    """Recognise the A1 quadruped JSON format so its error says what it is."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8", errors="replace"))
    except json.JSONDecodeError:
        return  # the DeepMimic loader reports the JSON error
    if isinstance(doc, dict) and "LoopMode" in doc and isinstance(doc.get("Frames"), list) and doc["Frames"]:
        width = len(doc["Frames"][0]) if isinstance(doc["Frames"][0], list) else "?"
        raise MotionFormatError(
            path,
            f"this is a quadruped (AMP_for_hardware, {width} numbers per frame) clip; the humanoid needs "
            f"DeepMimic humanoid3d clips ({FRAME_WIDTH} numbers per frame)",
        )


def load_npz(path: Path, character: Character) -> Motion:
    try:
        z = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, ValueError, OSError) as e:
        raise MotionFormatError(path, f"not a readable .npz file: {e}") from None
    with z:
        keys = set(z.files)
        need = {"format", "version", "character", "dof_names", "times", "qpos", "qvel", "loop"}
        if missing := sorted(need - keys):
            raise MotionFormatError(path, f"missing keys {missing}; is this an amprl motion .npz?")
        if str(z["format"]) != NPZ_FORMAT or int(z["version"]) != NPZ_VERSION:
            raise MotionFormatError(path, f"format {str(z['format'])!r} v{int(z['version'])}, expected {NPZ_FORMAT!r} v{NPZ_VERSION}")
        if str(z["character"]) != character.spec.name:
            raise MotionFormatError(path, f"clip is for character '{z['character']}', not '{character.spec.name}'", field="character")
        dof_names = tuple(str(n) for n in z["dof_names"])
        if dof_names != character.dof_names:
            raise MotionFormatError(path, "DoF order does not match the character's", field="dof_names")
        times, qpos, qvel = z["times"], z["qpos"], z["qvel"]
        loop = str(z["loop"])
        name = str(z["name"]) if "name" in keys else path.stem
        source = str(z["source"]) if "source" in keys else str(path)
    if loop not in LOOP_MODES:
        raise MotionFormatError(path, f"must be one of {LOOP_MODES}, got {loop!r}", field="loop")
    T = len(times)
    if qpos.shape != (T, character.nq):
        raise MotionFormatError(path, f"shape {qpos.shape}, expected [{T}, {character.nq}]", field="qpos")
    if qvel.shape != (T, character.nv):
        raise MotionFormatError(path, f"shape {qvel.shape}, expected [{T}, {character.nv}]", field="qvel")
    for key, arr in (("times", times), ("qpos", qpos), ("qvel", qvel)):
        check_finite(path, key, np.asarray(arr))
    norms = np.linalg.norm(qpos[:, 3:7], axis=-1)
    if (norms < 1e-6).any():
        raise MotionFormatError(path, "root quaternion has zero length", frame=int(np.argmin(norms)), field="qpos")
    qpos = qpos.copy()
    off = np.abs(norms - 1.0) > 1e-12  # leave unit quaternions bit-exact
    qpos[off, 3:7] /= norms[off, None]
    return Motion(name=name, times=times, qpos=qpos, qvel=qvel, loop=loop, source=source, character=character.spec.name)


def save_npz(motion: Motion, path: str | Path, character: Character | None = None) -> Path:
    character = character or load_character(motion.character)
    path = Path(path)
    if path.suffix.lower() != ".npz":
        raise MotionFormatError(path, "output must end in .npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(
        tmp,
        format=np.array(NPZ_FORMAT),
        version=np.array(NPZ_VERSION),
        character=np.array(character.spec.name),
        dof_names=np.array(character.dof_names),
        times=motion.times,
        qpos=motion.qpos,
        qvel=motion.qvel,
        loop=np.array(motion.loop),
        name=np.array(motion.name),
        source=np.array(motion.source),
    )
    tmp.replace(path)
    return path
