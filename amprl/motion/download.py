"""Fetch published mocap clips at a pinned upstream commit, verify them, keep them in a cache.

* Source: DeepMimic (MIT), ``xbpeng/DeepMimic`` at commit :data:`DEEPMIMIC_COMMIT`; each clip's
  sha256 is pinned here, so a changed or corrupted file is refused, never used.
* Cache: ``$AMPRL_CACHE`` (default ``~/.cache/amprl``) ``/deepmimic/<commit>/<file>``.
* Mirror: ``$AMPRL_MIRROR`` replaces the upstream base URL (the folder that holds ``motions/``).
* Names: ``deepmimic:walk`` resolves to the cached ``humanoid3d_walk.txt``.
"""

from __future__ import annotations

import hashlib
import os
import urllib.error
import urllib.request
from pathlib import Path

from amprl.errors import DownloadError

DEEPMIMIC_COMMIT = "1f915c52fcd4b95b5f5f15b759ae91bd81e9a801"
DEEPMIMIC_BASE = f"https://raw.githubusercontent.com/xbpeng/DeepMimic/{DEEPMIMIC_COMMIT}/data"
DEEPMIMIC_SHA256 = {
    "walk": "32d082c3599bc40aac50b1afa196ff1e2cf3842bb40f0541ab088845f6328a41",
    "run": "2cbe488023b243e5769299158ce7c78875ec4b701a2ffe6c0beeaf83d16ca87b",
    "jog": "8664855dc19871fe859b543cd27d113e6f85769cb3fe7819efb47a0341bc6fd9",
    "spinkick": "e293f84c00e5a3cefaf8e9e9952ac39cfcdc8a9d445b5c1d24c67a271c97d43c",
    "backflip": "ffc5e117f69364e239eeedc86d6a30ab854500a375a1c137a405f1b7652905e6",
    "roll": "50d75c2243b2859f8dcae4ad8fa14b59054dd9ee529b4fb52ec14470cd982c55",
}
SOURCES = {"deepmimic": DEEPMIMIC_SHA256}


def cache_dir() -> Path:
    return Path(os.environ.get("AMPRL_CACHE", Path.home() / ".cache" / "amprl"))


def deepmimic_path(clip: str) -> Path:
    return cache_dir() / "deepmimic" / DEEPMIMIC_COMMIT[:12] / f"humanoid3d_{clip}.txt"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def download_deepmimic(clips: list[str] | None = None, *, timeout: float = 30.0, log=print) -> list[Path]:
    """Download (or find in the cache) the named clips; returns their cached paths."""
    clips = list(clips or DEEPMIMIC_SHA256)
    unknown = [c for c in clips if c not in DEEPMIMIC_SHA256]
    if unknown:
        raise DownloadError(f"unknown DeepMimic clip(s) {unknown}; known: {', '.join(DEEPMIMIC_SHA256)}")
    base = os.environ.get("AMPRL_MIRROR", DEEPMIMIC_BASE).rstrip("/")
    out = []
    for clip in clips:
        dest = deepmimic_path(clip)
        want = DEEPMIMIC_SHA256[clip]
        if dest.exists() and _sha256(dest) == want:
            log(f"cached   {clip:9s} {dest}")
            out.append(dest)
            continue
        url = f"{base}/motions/humanoid3d_{clip}.txt"
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_name(dest.name + ".part")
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
        log(f"fetched  {clip:9s} {dest}")
        out.append(dest)
    return out


def resolve_named_clip(name: str) -> Path:
    """``deepmimic:walk`` → the cached file (downloaded clips only; run ``amprl motions download``)."""
    source, _, clip = name.partition(":")
    if source not in SOURCES or clip not in SOURCES[source]:
        known = ", ".join(f"{s}:{c}" for s, cs in SOURCES.items() for c in cs)
        raise DownloadError(f"unknown clip name '{name}'; known: {known}")
    path = deepmimic_path(clip)
    if not path.exists():
        raise DownloadError(f"'{name}' is not in the cache ({path}); run: amprl motions download {source} --clips {clip}")
    return path
