"""docs/tutorial.md's command block, run as written on a fixture clip, with test-sized budgets: one training
iteration, and short eval and render episodes (appended by the `amprl` wrapper below)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

from tests.conftest import FIXTURES, REPO

WRAPPER = f"""
amprl() {{
  case "$1" in
    eval) "{sys.executable}" -m amprl.cli.main "$@" --episodes 2 --steps 20 ;;
    render) "{sys.executable}" -m amprl.cli.main "$@" --steps 10 --width 160 --height 120 ;;
    *) "{sys.executable}" -m amprl.cli.main "$@" ;;
  esac
}}
set -euo pipefail
"""


def tutorial_block() -> str:
    text = (REPO / "docs" / "tutorial.md").read_text()
    m = re.search(r"<!-- tested[^>]*-->\s*```bash\n(.*?)```", text, re.S)
    assert m, "docs/tutorial.md has no tested bash block"
    return m.group(1)


def test_the_tutorials_commands_run_as_written_on_a_fixture_clip(tmp_path):
    block = tutorial_block()
    assert block.count("amprl ") == 7  # the seven commands the page promises
    clip = FIXTURES / "deepmimic" / "motions" / "humanoid3d_walk.txt"
    out = tmp_path / "mine"
    env = {**os.environ, "CLIP": str(clip), "OUT": str(out), "SAMPLES": "4096",
           "AMPRL_FIXTURES": str(FIXTURES)}
    r = subprocess.run(["bash", "-c", WRAPPER + block], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    for f in ("mine-clip.npz", "mine-clip.mp4", "mine.mp4", "mine/checkpoint.pt", "mine/config.yaml"):
        assert (tmp_path / f).stat().st_size > 0, f
    evaluated = next(json.loads(x) for x in r.stdout.splitlines() if x.startswith('{"episode_length"'))
    assert evaluated["episode_length"] > 0 and evaluated["pose_error_m"] > 0
    assert "reaching target" in r.stdout  # the playback table
