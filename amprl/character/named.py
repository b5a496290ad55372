"""Characters named by their upstream source: ``deepmimic:dog3d`` is DeepMimic's dog3d at the pinned commit.

Its character file and PD controller file are fetched into the cache (:mod:`amprl.download`, sha256
pinned) and converted there by ``amprl characters convert``'s code into an MJCF and its mapping. The conversion
runs on every load (a few ms; ``write_character`` rewrites a file only when this amprl writes it differently, and
atomically), so processes that load the character at once (a cluster's actors) read whole files and an amprl
whose converter changed never reads an older one's output.
"""

from __future__ import annotations

from pathlib import Path

from amprl.errors import CharacterError

PREFIX = "deepmimic:"


def is_named(name: str) -> bool:
    return name.startswith(PREFIX)


def named_character_xml(name: str) -> Path:
    """``deepmimic:dog3d`` → the path of its converted MJCF in the cache (fetching its files if they are not
    cached yet, said on stderr)."""
    from amprl.character.deepmimic_file import load_character_file
    from amprl.character.deepmimic_mjcf import write_character
    from amprl.download import DEEPMIMIC_CHARACTERS, to_stderr, cached_path, fetch_character

    stem = name[len(PREFIX):]
    if stem not in DEEPMIMIC_CHARACTERS:
        raise CharacterError(f"unknown character '{name}' (known: humanoid, "
                             f"{', '.join(PREFIX + c for c in DEEPMIMIC_CHARACTERS)}; or the path of an MJCF written "
                             "by amprl characters convert)")
    (char_rel, _), (ctrl_rel, _) = DEEPMIMIC_CHARACTERS[stem]
    char_file, ctrl_file = cached_path(char_rel), cached_path(ctrl_rel)
    if not (char_file.exists() and ctrl_file.exists()):
        char_file, ctrl_file = fetch_character(stem, log=to_stderr)
    xml, _ = write_character(load_character_file(char_file, ctrl_file), char_file.parent / "converted" / f"{stem}.xml")
    return xml
