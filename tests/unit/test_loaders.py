"""Loaders: real fixture clips load with the right timing; bad files give errors that name the problem."""

import io
import json
import shutil

import numpy as np
import pytest

from amprl.errors import MotionFormatError, UnsafePickleError
from amprl.motion.deepmimic import load_deepmimic
from amprl.motion.io import load_motion, save_npz
from amprl.motion.poselib import load_poselib
from tests.conftest import DEEPMIMIC_CLIPS, POSELIB_CLIPS

# frames, length (s), loop — fixtures README §1.2 and §2.3
EXPECTED = {
    "humanoid3d_walk.txt": (39, 1.2666, "wrap"),
    "humanoid3d_run.txt": (25, 0.8000, "wrap"),
    "humanoid3d_jog.txt": (26, 0.8333, "wrap"),
    "humanoid3d_spinkick.txt": (78, 1.2833, "wrap"),
    "humanoid3d_backflip.txt": (29, 1.7500, "wrap"),
    "humanoid3d_roll.txt": (121, 2.0159, "wrap"),
    "amp_humanoid_walk.npy": (154, 2.55, "none"),
    "amp_humanoid_run.npy": (82, 1.35, "none"),
    "amp_humanoid_backflip.npy": (29, 1.75, "none"),
}


@pytest.mark.parametrize("path", DEEPMIMIC_CLIPS + POSELIB_CLIPS, ids=lambda p: p.name)
def test_fixture_clip_loads_with_its_frames_length_and_loop(path, character):
    m = load_motion(path, character)
    frames, length, loop = EXPECTED[path.name]
    assert m.num_frames == frames
    assert m.length == pytest.approx(length, abs=1e-3)
    assert m.loop == loop
    assert np.all(np.isfinite(m.qpos)) and np.all(np.isfinite(m.qvel))
    np.testing.assert_allclose(np.linalg.norm(m.qpos[:, 3:7], axis=1), 1.0, atol=1e-12)


def test_irregular_frame_durations_give_irregular_times(fixtures):
    raw = load_deepmimic(fixtures / "deepmimic/motions/humanoid3d_roll.txt")
    dt = np.diff(raw.times)
    assert dt.min() == pytest.approx(0.016666, abs=1e-6)
    assert dt.max() == pytest.approx(0.032666, abs=1e-6)


def test_non_unit_quaternions_are_normalised(fixtures):
    doc = json.loads((fixtures / "deepmimic/motions/humanoid3d_backflip.txt").read_text())
    norms = np.linalg.norm(np.array(doc["Frames"])[:, 16:20], axis=1)
    assert norms.min() < 0.99 or norms.max() > 1.01  # the file really has non-unit ones
    raw = load_deepmimic(fixtures / "deepmimic/motions/humanoid3d_backflip.txt")
    np.testing.assert_allclose(np.linalg.norm(raw.local_quat["right_thigh"], axis=1), 1.0)


def test_poselib_fps_of_every_type_is_read(character):
    fps = {p.name: load_poselib(p, character.body_names).meta["fps"] for p in POSELIB_CLIPS}
    assert fps == {"amp_humanoid_backflip.npy": 16.0, "amp_humanoid_run.npy": 60.0, "amp_humanoid_walk.npy": 60.0}


def test_npz_round_trip_is_exact(tmp_path, fixtures, character):
    m = load_motion(fixtures / "deepmimic/motions/humanoid3d_roll.txt", character)
    out = save_npz(m, tmp_path / "roll.npz", character)
    back = load_motion(out, character)
    np.testing.assert_array_equal(back.times, m.times)
    np.testing.assert_array_equal(back.qpos, m.qpos)
    np.testing.assert_array_equal(back.qvel, m.qvel)
    assert (back.loop, back.name) == (m.loop, m.name)
    with np.load(out, allow_pickle=False) as z:  # plain arrays only
        assert str(z["format"]) == "amprl-motion"


# ---- bad input ----------------------------------------------------------------------------------

def _dm(tmp_path, frames, name="clip.txt", **extra):
    p = tmp_path / name
    p.write_text(json.dumps({"Loop": "wrap", "Frames": frames, **extra}))
    return p


def _frames(fixtures, n=3):
    return json.loads((fixtures / "deepmimic/motions/humanoid3d_walk.txt").read_text())["Frames"][:n]


def test_truncated_json_names_the_file_and_says_truncated(tmp_path, fixtures):
    text = (fixtures / "deepmimic/motions/humanoid3d_walk.txt").read_text()
    p = tmp_path / "cut.txt"
    p.write_text(text[: len(text) // 2])
    with pytest.raises(MotionFormatError, match=r"cut\.txt: not valid JSON.*truncated"):
        load_motion(p)


def test_wrong_frame_width_names_the_frame(tmp_path, fixtures):
    frames = _frames(fixtures)
    frames[1] = frames[1][:40]
    with pytest.raises(MotionFormatError, match=r"clip\.txt, frame 1: has 40 numbers, expected 44"):
        load_motion(_dm(tmp_path, frames))


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_nan_or_inf_names_frame_and_field(tmp_path, fixtures, bad):
    frames = _frames(fixtures)
    frames[2][17] = bad  # inside the right hip quaternion
    with pytest.raises(MotionFormatError, match=r"frame 2, field 'right_hip': value is NaN or infinite"):
        load_motion(_dm(tmp_path, frames))


def test_zero_length_quaternion_names_frame_and_field(tmp_path, fixtures):
    frames = _frames(fixtures)
    frames[1][39:43] = [0, 0, 0, 0]
    with pytest.raises(MotionFormatError, match=r"frame 1, field 'left_shoulder': quaternion has zero length"):
        load_motion(_dm(tmp_path, frames))


def test_non_positive_duration_is_refused(tmp_path, fixtures):
    frames = _frames(fixtures)
    frames[0][0] = 0.0
    with pytest.raises(MotionFormatError, match=r"frame 0, field 'duration': frame duration must be > 0"):
        load_motion(_dm(tmp_path, frames))


def test_bad_loop_mode_and_non_numbers(tmp_path, fixtures):
    with pytest.raises(MotionFormatError, match="'Loop' must be one of"):
        load_motion(_dm(tmp_path, _frames(fixtures), Loop="forever"))
    frames = _frames(fixtures)
    frames[0][5] = "x"
    with pytest.raises(MotionFormatError, match=r"frame 0: column 5 is 'x', not a number"):
        load_motion(_dm(tmp_path, frames))


def test_unsupported_file_type_and_missing_file(tmp_path):
    p = tmp_path / "clip.bvh"
    p.write_text("HIERARCHY")
    with pytest.raises(MotionFormatError, match=r"clip\.bvh: unsupported file type '.bvh'"):
        load_motion(p)
    with pytest.raises(MotionFormatError, match="no such file"):
        load_motion(tmp_path / "nope.txt")


def test_quadruped_clip_is_named_as_another_skeleton(fixtures):
    with pytest.raises(MotionFormatError, match="quadruped"):
        load_motion(fixtures / "amp_for_hardware_a1/mocap_motions/trot0.txt")


def _write_pickled_npy(path, obj):
    buf = io.BytesIO()
    arr = np.empty((), dtype=object)
    arr[()] = obj
    np.save(buf, arr, allow_pickle=True)
    path.write_bytes(buf.getvalue())


def _poselib_dict(fixtures):
    from amprl.motion.poselib import safe_load_npy_object

    return safe_load_npy_object(fixtures / "amp_humanoid/motions/amp_humanoid_run.npy")


def test_unknown_body_names_are_listed(tmp_path, fixtures):
    d = _poselib_dict(fixtures)
    d["skeleton_tree"]["node_names"] = ["pelvis", "chest"] + list(d["skeleton_tree"]["node_names"][2:])
    p = tmp_path / "renamed.npy"
    _write_pickled_npy(p, d)
    with pytest.raises(MotionFormatError, match=r"renamed\.npy, field 'skeleton_tree.node_names': unknown body names \['chest'\]"):
        load_motion(p)


def test_nan_in_poselib_rotation_names_frame(tmp_path, fixtures):
    d = _poselib_dict(fixtures)
    d["rotation"]["arr"] = d["rotation"]["arr"].copy()
    d["rotation"]["arr"][7, 3, 1] = np.nan
    p = tmp_path / "nan.npy"
    _write_pickled_npy(p, d)
    with pytest.raises(MotionFormatError, match=r"frame 7, field 'rotation\[right_upper_arm\]'"):
        load_motion(p)


class _Evil:
    def __reduce__(self):
        import os

        return (os.system, ("touch PWNED_BY_PICKLE",))


def test_pickle_that_imports_anything_else_is_refused_without_running(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = tmp_path / "evil.npy"
    _write_pickled_npy(p, {"rotation": _Evil()})
    with pytest.raises(UnsafePickleError, match=r"evil\.npy: the pickle asks for '(posix|os|nt)\.system'"):
        load_motion(p)
    assert not (tmp_path / "PWNED_BY_PICKLE").exists()


def test_corrupt_npy_and_plain_array_npy(tmp_path):
    p = tmp_path / "junk.npy"
    p.write_bytes(b"not numpy at all")
    with pytest.raises(MotionFormatError, match=r"junk\.npy: not a NumPy \.npy file"):
        load_motion(p)
    q = tmp_path / "plain.npy"
    np.save(q, np.zeros((3, 4)))
    with pytest.raises(MotionFormatError, match="expected a pickled SkeletonMotion"):
        load_motion(q)
    cut = tmp_path / "cut.npy"
    good = (tmp_path / "g.npy")
    _write_pickled_npy(good, {"a": np.zeros(100)})
    cut.write_bytes(good.read_bytes()[:-50])
    with pytest.raises(MotionFormatError, match="corrupt or truncated pickle"):
        load_motion(cut)


def test_npz_for_another_character_or_bad_shape(tmp_path, fixtures, character):
    m = load_motion(fixtures / "deepmimic/motions/humanoid3d_walk.txt", character)
    out = save_npz(m, tmp_path / "w.npz", character)
    z = dict(np.load(out))
    z["character"] = np.array("dog")
    np.savez(tmp_path / "dog.npz", **z)
    with pytest.raises(MotionFormatError, match="clip is for character 'dog'"):
        load_motion(tmp_path / "dog.npz", character)
    z = dict(np.load(out))
    z["qpos"] = z["qpos"][:, :30]
    np.savez(tmp_path / "short.npz", **z)
    with pytest.raises(MotionFormatError, match=r"field 'qpos': shape \(39, 30\), expected \[39, 35\]"):
        load_motion(tmp_path / "short.npz", character)
    shutil.copy(out, tmp_path / "notzip.npz")
    (tmp_path / "notzip.npz").write_bytes(b"garbage")
    with pytest.raises(MotionFormatError, match="not a readable .npz"):
        load_motion(tmp_path / "notzip.npz", character)
