"""Fetch published mocap clips and characters at a pinned upstream commit, verify them, keep them in a cache.

* Source: DeepMimic (MIT), ``xbpeng/DeepMimic`` at commit :data:`DEEPMIMIC_COMMIT`; each file's sha256 is
  pinned here, so a changed or corrupted file is refused, never used.
* Cache: ``$AMPRL_CACHE`` (default ``~/.cache/amprl``) ``/deepmimic/<commit>/<file>``.
* Mirror: ``$AMPRL_MIRROR`` replaces the upstream base URL (the folder that holds ``motions/``, ``characters/``
  and ``controllers/``).
* Names: ``deepmimic:walk`` resolves to the cached ``humanoid3d_walk.txt``, ``deepmimic:dog3d_trot`` to
  ``dog3d_trot.txt``; a clip named on the command line that is not cached yet is fetched then. A dog clip brings
  its character (``deepmimic:dog3d``: the character file and its PD controller file, converted on first use by
  :mod:`amprl.character.named`).
"""

from __future__ import annotations

import hashlib
import os
import sys
import urllib.error
import urllib.request
from pathlib import Path

from amprl.errors import DownloadError

DEEPMIMIC_COMMIT = "1f915c52fcd4b95b5f5f15b759ae91bd81e9a801"
DEEPMIMIC_BASE = f"https://raw.githubusercontent.com/xbpeng/DeepMimic/{DEEPMIMIC_COMMIT}/data"
# name → (path under data/, sha256). The dog's files are the ones in ../shared/fixtures/deepmimic_dog3d, whose
# git blob ids are upstream's at this commit (its README §5.2).
DEEPMIMIC_CLIPS = {
    "walk": ("motions/humanoid3d_walk.txt", "32d082c3599bc40aac50b1afa196ff1e2cf3842bb40f0541ab088845f6328a41"),
    "run": ("motions/humanoid3d_run.txt", "2cbe488023b243e5769299158ce7c78875ec4b701a2ffe6c0beeaf83d16ca87b"),
    "jog": ("motions/humanoid3d_jog.txt", "8664855dc19871fe859b543cd27d113e6f85769cb3fe7819efb47a0341bc6fd9"),
    "spinkick": ("motions/humanoid3d_spinkick.txt",
                 "e293f84c00e5a3cefaf8e9e9952ac39cfcdc8a9d445b5c1d24c67a271c97d43c"),
    "backflip": ("motions/humanoid3d_backflip.txt",
                 "ffc5e117f69364e239eeedc86d6a30ab854500a375a1c137a405f1b7652905e6"),
    "roll": ("motions/humanoid3d_roll.txt", "50d75c2243b2859f8dcae4ad8fa14b59054dd9ee529b4fb52ec14470cd982c55"),
    "dog3d_trot": ("motions/dog3d_trot.txt", "e8ee3af631b8a05272176dea7a18d373085b11910b9a32647ba4274379392fb8"),
    "dog3d_pace": ("motions/dog3d_pace.txt", "fd4c721a9191a8c50c4d950f6c704c5e3218a1a3fc5993a5cc773db775caaa79"),
    "dog3d_canter": ("motions/dog3d_canter.txt", "fcb8e16b28a14683d1c91ed38562dc558b60d762e0a6082b3c2581364d413a5e"),
    "dog3d_spin": ("motions/dog3d_spin.txt", "c47884b02af12687f3fc7ce32c6936678fd9becb786b4a7ed889a5865da8fd65"),
}
# character → its character file and PD controller file
DEEPMIMIC_CHARACTERS = {
    "dog3d": (("characters/dog3d.txt", "c44ff08faa8d8c0dfbe1a76ebdb57df725372e21b015870d797fd239acb63810"),
              ("controllers/dog3d_rot_ctrl.txt", "0e2dadbce88a1ad8c7a2955181a358fde035e9a84aee088b3d2a4d09146efadc")),
}
SOURCES = {"deepmimic": DEEPMIMIC_CLIPS}


def cache_dir() -> Path:
    return Path(os.environ.get("AMPRL_CACHE", Path.home() / ".cache" / "amprl"))


def cached_path(rel: str) -> Path:
    """Where ``data/<rel>`` of the pinned commit is cached (flat: the file's own name)."""
    return cache_dir() / "deepmimic" / DEEPMIMIC_COMMIT[:12] / Path(rel).name


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def to_stderr(line: str) -> None:
    print(line, file=sys.stderr)


def fetch_file(rel: str, want: str, *, timeout: float = 30.0, log=print) -> Path:
    """``data/<rel>`` from the cache, or fetched from upstream (or ``$AMPRL_MIRROR``) and verified first."""
    dest = cached_path(rel)
    if dest.exists() and _sha256(dest) == want:
        log(f"cached   {rel:32s} {dest}")
        return dest
    url = f"{os.environ.get('AMPRL_MIRROR', DEEPMIMIC_BASE).rstrip('/')}/{rel}"
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(dest.name + f".{os.getpid()}.part")
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r, open(tmp, "wb") as f:
            f.write(r.read())
    except (urllib.error.URLError, OSError) as e:
        tmp.unlink(missing_ok=True)
        raise DownloadError(f"could not fetch {url}: {e}. Set AMPRL_MIRROR to a reachable copy of DeepMimic's data/ folder") from None
    got = _sha256(tmp)
    if got != want:
        tmp.unlink(missing_ok=True)
        raise DownloadError(f"{url}: sha256 {got} does not match the pinned {want}; the file was discarded")
    tmp.replace(dest)
    log(f"fetched  {rel:32s} {dest}")
    return dest


def character_of_clip(clip: str) -> str | None:
    """The DeepMimic character a clip needs besides amprl's humanoid (``dog3d_trot`` → ``dog3d``), or None."""
    stem = clip.split("_")[0]
    return stem if stem in DEEPMIMIC_CHARACTERS else None


def fetch_character(name: str, *, log=print) -> tuple[Path, Path]:
    """The cached character file and controller file of DeepMimic character ``name`` (fetched if missing)."""
    if name not in DEEPMIMIC_CHARACTERS:
        raise DownloadError(f"unknown DeepMimic character '{name}'; known: {', '.join(DEEPMIMIC_CHARACTERS)}")
    (char, char_sha), (ctrl, ctrl_sha) = DEEPMIMIC_CHARACTERS[name]
    return fetch_file(char, char_sha, log=log), fetch_file(ctrl, ctrl_sha, log=log)


def download_deepmimic(clips: list[str] | None = None, *, timeout: float = 30.0, log=print) -> list[Path]:
    """Download (or find in the cache) the named clips, and the character each dog clip needs; returns the clips'
    cached paths."""
    clips = list(clips or DEEPMIMIC_CLIPS)
    unknown = [c for c in clips if c not in DEEPMIMIC_CLIPS]
    if unknown:
        raise DownloadError(f"unknown DeepMimic clip(s) {unknown}; known: {', '.join(DEEPMIMIC_CLIPS)}")
    out = []
    for clip in clips:
        rel, want = DEEPMIMIC_CLIPS[clip]
        out.append(fetch_file(rel, want, timeout=timeout, log=log))
        if (character := character_of_clip(clip)) is not None:
            fetch_character(character, log=log)
    return out


def resolve_named_clip(name: str) -> Path:
    """``deepmimic:walk`` → the cached file, fetched first (said on stderr) if it is not cached yet."""
    source, _, clip = name.partition(":")
    if source not in SOURCES or clip not in SOURCES[source]:
        known = ", ".join(f"{s}:{c}" for s, cs in SOURCES.items() for c in cs)
        raise DownloadError(f"unknown clip name '{name}'; known: {known}")
    rel, want = DEEPMIMIC_CLIPS[clip]
    path = cached_path(rel)
    return path if path.exists() else fetch_file(rel, want, log=to_stderr)
