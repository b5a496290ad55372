"""`amprl motions ...` run as real subprocesses (and a real local HTTP server for download)."""

import functools
import http.server
import json
import os
import shutil
import subprocess
import sys
import threading

import imageio.v2 as imageio
import imageio_ffmpeg
import numpy as np
import pytest

from tests.conftest import DEEPMIMIC_CLIPS, POSELIB_CLIPS, REPO

INSPECT_KEYS = {"frames", "fps", "duration_s", "loop", "joint_limit_violations_deg", "min_foot_height_m",
                "max_floor_penetration_m", "deepest_body", "foot_contact_fraction", "max_replay_feature_error"}


def amprl(*args, env=None, check=True, cwd=REPO):
    full_env = {**os.environ, **(env or {})}
    r = subprocess.run([sys.executable, "-m", "amprl.cli.main", *map(str, args)], capture_output=True, text=True,
                       env=full_env, cwd=cwd, timeout=600)
    if check and r.returncode != 0:
        raise AssertionError(f"amprl {' '.join(map(str, args))} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    return r


def test_inspect_json_reports_replay_parity_for_every_deepmimic_clip():
    r = amprl("motions", "inspect", *DEEPMIMIC_CLIPS, "--json")
    reports = [json.loads(line) for line in r.stdout.splitlines()]
    assert len(reports) == len(DEEPMIMIC_CLIPS)
    for rep in reports:
        assert set(rep) == INSPECT_KEYS
        assert rep["max_replay_feature_error"] <= 1e-5
    walk = reports[[p.name for p in DEEPMIMIC_CLIPS].index("humanoid3d_walk.txt")]
    assert walk["frames"] == 39 and walk["loop"] == "wrap" and walk["joint_limit_violations_deg"] == {}
    assert walk["min_foot_height_m"] == pytest.approx(-0.005, abs=0.001)  # fixtures README: -0.5 cm
    assert walk["max_floor_penetration_m"] == pytest.approx(0.005, abs=0.001) and walk["deepest_body"].endswith("foot")
    # a walk: each foot on the ground about two thirds of the cycle (double support), never always or never
    assert all(0.55 < f < 0.8 for f in walk["foot_contact_fraction"].values())


def test_inspect_table_folders_and_names(fixtures):
    r = amprl("motions", "inspect", fixtures / "amp_humanoid/motions", "builtin:walk")
    for name in ("154", "82", "29", "67"):  # frame counts of the three .npy clips and the builtin walk
        assert name in r.stdout


def test_inspect_bad_file_is_one_clear_line_and_the_rest_still_reported(tmp_path, fixtures):
    bad = tmp_path / "broken.txt"
    bad.write_text('{"Loop": "wrap", "Frames": [[0.03, 1, 2')
    r = amprl("motions", "inspect", bad, fixtures / "deepmimic/motions/humanoid3d_walk.txt", "--json", check=False)
    assert r.returncode == 2
    assert "broken.txt: not valid JSON" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stdout.splitlines()) == 1  # the good file is still reported


def test_unknown_name_and_unsupported_type_exit_with_an_error_not_a_traceback(tmp_path):
    r = amprl("motions", "convert", "deepmimic:moonwalk", tmp_path / "x.npz", check=False)
    assert r.returncode == 2 and "unknown clip name 'deepmimic:moonwalk'" in r.stderr and "Traceback" not in r.stderr


def test_convert_any_format_to_npz_and_back(tmp_path):
    for src in (DEEPMIMIC_CLIPS[0], POSELIB_CLIPS[0]):
        out = tmp_path / (src.stem + ".npz")
        amprl("motions", "convert", src, out)
        rep = json.loads(amprl("motions", "inspect", out, "--json").stdout)
        orig = json.loads(amprl("motions", "inspect", src, "--json").stdout)
        assert rep == orig
    amprl("motions", "convert", "builtin:walk", tmp_path / "walk30.npz", "--fps", "30")
    with np.load(tmp_path / "walk30.npz") as z:
        assert np.allclose(np.diff(z["times"]), 1 / 30)


@pytest.fixture
def mirror(tmp_path, fixtures):
    """A real HTTP server on loopback serving a copy of DeepMimic's data/ layout (the humanoid's and the dog's)."""
    root = tmp_path / "mirror"
    shutil.copytree(fixtures / "deepmimic", root)
    shutil.copytree(fixtures / "deepmimic_dog3d", root, dirs_exist_ok=True)
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(root))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield root, f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()


def test_download_fetches_verifies_and_caches(tmp_path, mirror, fixtures):
    root, url = mirror
    env = {"AMPRL_MIRROR": url, "AMPRL_CACHE": str(tmp_path / "cache")}
    r = amprl("motions", "download", "deepmimic", "--clips", "walk,backflip", env=env)
    assert r.stdout.count("fetched") == 2
    cached = sorted((tmp_path / "cache/deepmimic").rglob("*.txt"))
    assert [p.name for p in cached] == ["humanoid3d_backflip.txt", "humanoid3d_walk.txt"]
    for p in cached:
        assert p.read_bytes() == (fixtures / "deepmimic/motions" / p.name).read_bytes()
    again = amprl("motions", "download", "deepmimic", "--clips", "walk", env=env)
    assert "cached" in again.stdout
    rep = json.loads(amprl("motions", "inspect", "deepmimic:walk", "--json", env=env).stdout)
    assert rep["frames"] == 39


def test_a_dog_clip_brings_the_dogs_character_and_controller_files(tmp_path, mirror, fixtures):
    _, url = mirror
    env = {"AMPRL_MIRROR": url, "AMPRL_CACHE": str(tmp_path / "cache")}
    r = amprl("motions", "download", "deepmimic", "--clips", "dog3d_trot", env=env)
    assert r.stdout.count("fetched") == 3
    dog = fixtures / "deepmimic_dog3d"
    for rel in ("motions/dog3d_trot.txt", "characters/dog3d.txt", "controllers/dog3d_rot_ctrl.txt"):
        (cached,) = (tmp_path / "cache/deepmimic").rglob(rel.split("/")[1])
        assert cached.read_bytes() == (dog / rel).read_bytes()
    rep = json.loads(amprl("motions", "inspect", "--json", "--character", "deepmimic:dog3d", "deepmimic:dog3d_trot",
                           env=env).stdout)
    assert rep["frames"] == 32 and rep["max_replay_feature_error"] <= 1e-5


def test_the_dog_trains_in_one_command_on_an_empty_cache(tmp_path, mirror):
    """`amprl train` with the dog and its clip named: both fetched (sha256-checked) and converted on first use, said
    on stderr; the run stores the name, and a second process reads the cached conversion."""
    _, url = mirror
    env = {"AMPRL_MIRROR": url, "AMPRL_CACHE": str(tmp_path / "cache")}
    run = tmp_path / "run"
    tiny = ["env.num_envs=4", "train.steps_per_iteration=16", "ppo.hidden=[32]", "amp.hidden=[32]",
            "amp.replay_size=1000", "amp.batch_size=16", "amp.updates_per_iteration=1"]
    r = amprl("train", "--set", "character.name=deepmimic:dog3d", "--motion", "deepmimic:dog3d_trot", "--out", run,
              "--max-samples", "128", *[x for t in tiny for x in ("--set", t)], env=env)
    assert r.stderr.count("fetched") == 3, r.stderr
    assert "character:\n  name: deepmimic:dog3d" in (run / "config.yaml").read_text()
    (xml,) = (tmp_path / "cache/deepmimic").rglob("converted/dog3d.xml")
    mtime = xml.stat().st_mtime_ns
    e = amprl("eval", run, "--episodes", "1", "--json", env=env)
    assert json.loads(e.stdout)["episode_length"] >= 1 and "fetched" not in e.stderr
    assert xml.stat().st_mtime_ns == mtime  # the same conversion: not rewritten


def test_an_unknown_named_character_is_one_line(tmp_path):
    r = amprl("train", "--set", "character.name=deepmimic:cat3d", "--out", tmp_path / "run", check=False)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "character.name must be humanoid, deepmimic:dog3d or the path" in r.stderr


def test_download_refuses_a_file_with_the_wrong_checksum(tmp_path, mirror):
    root, url = mirror
    p = root / "motions/humanoid3d_run.txt"
    p.write_bytes(p.read_bytes().replace(b"0.", b"1.", 1))
    env = {"AMPRL_MIRROR": url, "AMPRL_CACHE": str(tmp_path / "cache")}
    r = amprl("motions", "download", "deepmimic", "--clips", "run", env=env, check=False)
    assert r.returncode == 2 and "does not match the pinned" in r.stderr
    assert not list((tmp_path / "cache").rglob("humanoid3d_run.txt*"))


def test_download_unreachable_mirror_says_so(tmp_path):
    env = {"AMPRL_MIRROR": "http://127.0.0.1:9", "AMPRL_CACHE": str(tmp_path / "cache")}
    r = amprl("motions", "download", "deepmimic", "--clips", "walk", env=env, check=False)
    assert r.returncode == 2 and "could not fetch http://127.0.0.1:9/motions/humanoid3d_walk.txt" in r.stderr


def test_render_writes_a_playable_video_and_a_still(tmp_path, fixtures):
    out, still = tmp_path / "walk.mp4", tmp_path / "walk.png"
    amprl("motions", "render", fixtures / "deepmimic/motions/humanoid3d_walk.txt", "-o", out,
          "--width", "160", "--height", "120", "--fps", "15", "--cycles", "1", "--still", still)
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    assert meta["size"] == (160, 120)
    frames = [np.frombuffer(f, np.uint8).reshape(120, 160, 3) for f in reader]
    assert len(frames) == 19  # frames at 0, 1/15, ..., 18/15 s of a 1.2666 s clip
    img = imageio.imread(still)
    assert img.std() > 5  # not a blank frame
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 0.5  # it moves


@pytest.mark.parametrize("cmd", [[], ["motions"], ["motions", "inspect"], ["motions", "convert"],
                                 ["motions", "download"], ["motions", "render"]])
def test_every_command_has_help(cmd):
    r = amprl(*cmd, "--help")
    assert "Usage" in r.stdout
    for line in r.stdout.splitlines():
        if line.strip().startswith("│ --") and "--help" not in line:
            assert len(line.split("  ")) > 2, f"flag without help text: {line}"
