"""PD playback (amprl/motion/playback.py, `amprl motions playback`): the root rides the clip, the joints follow
through the character's own PD actuators. Real MuJoCo on the DeepMimic clips."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from amprl.character import load_character
from amprl.motion.playback import pd_playback
from amprl.motion.sources import load_spec
from tests.conftest import DEEPMIMIC_CLIPS, REPO

CLIPS = {c.stem.removeprefix("humanoid3d_"): c for c in DEEPMIMIC_CLIPS}


@pytest.fixture(scope="module")
def humanoid():
    return load_character()


def test_walk_is_within_reach_and_the_reaching_target_removes_the_pd_lag(humanoid):
    walk = load_spec(str(CLIPS["walk"]), humanoid)
    following = pd_playback(humanoid, walk)
    reaching = pd_playback(humanoid, walk, lead_iterations=20)
    # the PD controller trails a pose it is given as its target (kd/kp = 0.1 s on the legs): centimetres
    assert following["pose_error_m"] > 0.02, following["pose_error_m"]
    # with the target that reaches the pose, the walk is performed to about a millimetre, nothing beyond range
    assert reaching["pose_error_m"] < 0.005, reaching["pose_error_m"]
    assert all(j["target_clipped_deg"] == 0 for j in reaching["joints"].values())
    assert reaching["control_steps"] == int(walk.length * 30 + 1e-9)


def test_weaker_gains_leave_more_error(humanoid):
    walk = load_spec(str(CLIPS["walk"]), humanoid)
    assert pd_playback(humanoid, walk, gain_scale=0.1)["pose_error_m"] > 1.3 * pd_playback(humanoid, walk)["pose_error_m"]


def test_a_joint_the_clip_drives_past_its_range_is_named(humanoid):
    spin = load_spec(str(CLIPS["spinkick"]), humanoid)
    r = pd_playback(humanoid, spin, lead_iterations=10)
    worst = max(r["joints"], key=lambda k: r["joints"][k]["rms_error_deg"])
    assert worst == "right_hip", r["joints"][worst]
    assert r["joints"]["right_hip"]["target_clipped_deg"] > 20  # the kick's hip beyond the MJCF's range
    assert r["joints"]["right_hip"]["torque_saturation"] > 0.1


def test_the_command_reports_json_per_clip_and_refuses_a_missing_one(tmp_path):
    r = subprocess.run([sys.executable, "-m", "amprl.cli.main", "motions", "playback", str(CLIPS["walk"]), "--json",
                        "--lead-iterations", "5"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    row = json.loads(r.stdout.strip().splitlines()[-1])
    assert row["pose_error_m"] < row["pose_error_following_pose_m"] and "right_knee" in row["joints"]
    bad = subprocess.run([sys.executable, "-m", "amprl.cli.main", "motions", "playback", str(tmp_path / "nope.txt")],
                         cwd=REPO, capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "nope.txt" in bad.stderr and "Traceback" not in bad.stderr, bad.stderr


def test_the_separability_benchmark_names_every_feature_of_phi_once(humanoid):
    sys.path.append(str(REPO / "bench"))  # (after the packages: bench/cluster.py must not hide cluster/)
    import d_separability

    from amprl.features import amp_feature_dim

    groups = d_separability.feature_groups(humanoid)
    covered = [i for s in groups.values() for i in range(s.start, s.stop)]
    assert covered == list(range(amp_feature_dim(humanoid)))
    assert groups["joint velocities"].stop - groups["joint velocities"].start == humanoid.num_dof
