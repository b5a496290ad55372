"""Turning what a user names on the command line into motion files.

A motion spec is one of:

* a file (``.txt``/``.json`` DeepMimic, ``.npy`` poselib, ``.npz`` ours);
* a folder: every supported file directly inside it, sorted by name;
* ``deepmimic:<clip>``: a clip fetched by ``amprl motions download deepmimic``;
* ``builtin:walk``: the project's own parametric walk (:mod:`amprl.motion.synth`), made on the fly.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from amprl.character import Character, load_character
from amprl.errors import AmprlError, MotionFormatError
from amprl.download import resolve_named_clip
from amprl.motion.io import SUFFIXES, load_motion
from amprl.motion.motion import Motion

BUILTIN = ("builtin:walk",)
DEFAULT_MOTION = "builtin:walk"


def is_clip_name(spec: str) -> bool:
    """``builtin:walk`` / ``deepmimic:walk`` rather than a path (``C:\\…`` and existing files are paths)."""
    return spec in BUILTIN or (":" in spec and not Path(spec).exists() and len(spec.split(":")[0]) > 1)


def expand_specs(specs: Sequence[str]) -> list[str]:
    """Specs with folders expanded to their files; names are kept as names."""
    out: list[str] = []
    for spec in specs:
        if is_clip_name(spec):
            out.append(spec)
            continue
        p = Path(spec)
        if p.is_dir():
            files = sorted(f for f in p.iterdir() if f.suffix.lower() in SUFFIXES and f.is_file())
            if not files:
                raise AmprlError(f"{p}: folder holds no motion files ({', '.join(SUFFIXES)})")
            out.extend(str(f) for f in files)
        else:
            out.append(spec)
    return out


def load_spec(spec: str, character: Character | None = None) -> Motion:
    character = character or load_character()
    if spec == "builtin:walk":
        from amprl.motion.synth import synth_walk

        return synth_walk(character=character)
    if is_clip_name(spec):
        return load_motion(resolve_named_clip(spec), character)
    if not Path(spec).exists():
        raise MotionFormatError(spec, "no such file, folder or clip name (names: builtin:walk, deepmimic:<clip>)")
    return load_motion(spec, character)


def load_specs(specs: Sequence[str], character: Character | None = None) -> list[Motion]:
    return [load_spec(s, character) for s in expand_specs(specs)]
