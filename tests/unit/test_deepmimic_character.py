"""DeepMimic character files as MuJoCo models (`amprl characters convert`): the paper's dog, every frame of its
four clips through the MJCF against the character file's own tree, and the converted humanoid3d against
amprl's hand-written humanoid."""

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

import amprl.character.deepmimic_mjcf as dm
from amprl.character import load_character
from amprl.character.deepmimic_file import CharacterFileError, load_character_file
from tests.conftest import FIXTURES, REPO

DOG = FIXTURES / "deepmimic_dog3d"
HUMANOID = FIXTURES / "deepmimic"
DOG_CLIPS = ["trot", "pace", "canter", "spin"]


def converted(char):
    return mujoco.MjModel.from_xml_string(dm.to_mjcf(char, "converted"))


def frames(path):
    return np.asarray(json.loads(path.read_text())["Frames"], dtype=float)


@pytest.fixture(scope="module")
def dog():
    char = load_character_file(DOG / "characters" / "dog3d.txt", DOG / "controllers" / "dog3d_rot_ctrl.txt")
    return char, converted(char)


@pytest.mark.parametrize("clip", DOG_CLIPS)
def test_every_dog_frame_through_the_mjcf_matches_the_character_files_own_tree_within_a_micrometre(dog, clip):
    char, model = dog
    f = frames(DOG / "motions" / f"dog3d_{clip}.txt")
    assert f.shape[1] == char.frame_size == 84
    err = dm.fk_errors(char, model, f)
    assert len(err) == len(f) and err.max() < 1e-6  # (the goal is 1 mm; it is exact to rounding)


def test_the_check_sees_a_wrong_convention(dog, monkeypatch):
    """A revolute hinge with the DeepMimic angle un-negated (the classic sign slip) moves the dog's feet by cm."""
    char, model = dog
    real = dm.hinges
    monkeypatch.setattr(dm, "hinges", lambda j: [(n, a, r, 1) for n, a, r, _ in real(j)])
    assert dm.fk_errors(char, model, frames(DOG / "motions" / "dog3d_trot.txt")).max() > 0.01


def test_the_dog_is_23_bodies_of_58_dof_with_the_controllers_gains_and_its_toes_and_fingers_as_end_effectors(dog):
    char, model = dog
    assert model.nbody - 1 == 23 and model.nv - 6 == 18 * 3 + 4 and model.nu == model.nv - 6
    assert model.body_mass.sum() == pytest.approx(sum(b.mass for b in char.bodies))
    assert all(model.actuator_trnid[u, 0] == u + 1 for u in range(model.nu))  # actuator i drives DoF i
    u = model.actuator("spine0_x").id
    assert model.actuator_gainprm[u, 0] == 500 and -model.actuator_biasprm[u, 2] == 50  # Kp, Kd of dog3d_rot_ctrl
    assert tuple(model.actuator_forcerange[u]) == (-200, 200)  # spine0's TorqueLim
    knee = model.joint("left_leg").id  # DeepMimic [-3.14, 0] about +z → MuJoCo [0, 3.14] about +y
    assert model.jnt_limited[knee] and tuple(model.jnt_range[knee]) == pytest.approx((0, 3.14))
    assert not model.jnt_limited[model.joint("spine0_x").id]  # DeepMimic's low > high: unlimited
    assert dm.mapping(char)["end_effectors"] == ["left_finger", "right_finger", "left_toe", "right_toe"]


def test_the_converted_humanoid3d_is_amprls_humanoid_but_for_its_joint_ranges():
    """Same bodies in the same order, masses, offsets, DoF order and axes, gains and torque limits. The
    difference, named: amprl's ranges are the AMP humanoid's (e.g. knee 0..160°), the converted ones
    DeepMimic's own (knee 0..180°; every spherical axis symmetric)."""
    char = load_character_file(HUMANOID / "characters" / "humanoid3d.txt",
                               HUMANOID / "controllers" / "humanoid3d_rot_ctrl.txt")
    a, b = converted(char), load_character().model
    assert a.nbody == b.nbody and a.nv == b.nv and a.nu == b.nu
    np.testing.assert_allclose(a.body_mass, b.body_mass, rtol=0.01)
    np.testing.assert_allclose(a.body_pos[2:], b.body_pos[2:], atol=1e-6)  # (the root's rest height differs)
    np.testing.assert_allclose(a.jnt_axis, b.jnt_axis)
    np.testing.assert_allclose(a.actuator_gainprm[:, 0], b.actuator_gainprm[:, 0])
    np.testing.assert_allclose(a.actuator_biasprm[:, 2], b.actuator_biasprm[:, 2])
    np.testing.assert_allclose(a.actuator_forcerange, b.actuator_forcerange)
    knee_a, knee_b = a.joint("right_knee").id, b.joint("right_knee").id
    assert np.degrees(a.jnt_range[knee_a, 1]) == pytest.approx(179.9, abs=0.1)
    assert np.degrees(b.jnt_range[knee_b, 1]) == pytest.approx(160)
    m = dm.mapping(char)  # the frame columns of fixtures README §4.3
    cols = {j["name"]: j["columns"] for j in m["joints"]}
    assert cols["chest"] == [8, 9, 10, 11] and cols["right_knee"] == [20] and cols["left_elbow"] == [43]
    assert cols["right_wrist"] == [] and m["frame_size"] == 44


@pytest.mark.parametrize("text, culprit", [
    ("not json", "not valid JSON"), ('{"Skeleton": {}}', "no Skeleton.Joints"),
    ('{"Skeleton": {"Joints": [{"ID": 0, "Name": "root", "Type": "ball", "Parent": -1}]}}', "joint type 'ball'"),
    ('{"Skeleton": {"Joints": [{"ID": 0, "Name": "root", "Type": "none", "Parent": -1, "AttachX": 0, "AttachY": 0, '
     '"AttachZ": 0}]}, "BodyDefs": []}', "one body per joint")])
def test_a_bad_character_file_is_one_line_naming_the_problem(tmp_path, text, culprit):
    f = tmp_path / "char.txt"
    f.write_text(text)
    with pytest.raises(CharacterFileError) as e:
        load_character_file(f)
    assert culprit in str(e.value) and str(f) in str(e.value) and "\n" not in str(e.value)


def test_the_cli_writes_the_mjcf_and_its_mapping_checks_clips_and_refuses_a_foreign_clip(tmp_path):
    out = tmp_path / "dog3d.xml"
    cli = [sys.executable, "-m", "amprl.cli.main", "characters", "convert", str(DOG / "characters" / "dog3d.txt"),
           "--controller", str(DOG / "controllers" / "dog3d_rot_ctrl.txt"), "-o", str(out)]
    r = subprocess.run([*cli, "--check", str(DOG / "motions" / "dog3d_trot.txt"), "--json"], cwd=REPO,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["dofs"] == 58 and report["fk_error_mm"]["dog3d_trot.txt"] < 1e-3
    assert mujoco.MjModel.from_xml_path(str(out)).nu == 58
    assert json.loads((tmp_path / "dog3d.mapping.json").read_text())["frame_size"] == 84
    again = subprocess.run(cli, cwd=REPO, capture_output=True, text=True)
    assert again.returncode == 2 and "exists; pass --force" in again.stderr
    foreign = subprocess.run([*cli, "--force", "--check", str(HUMANOID / "motions" / "humanoid3d_walk.txt")], cwd=REPO,
                             capture_output=True, text=True)
    assert foreign.returncode == 2 and "44 numbers" in foreign.stderr and "needs 84" in foreign.stderr


@pytest.fixture(scope="module")
def dog_files(tmp_path_factory):
    out = tmp_path_factory.mktemp("dog") / "dog3d.xml"
    dm.write_character(load_character_file(DOG / "characters" / "dog3d.txt", DOG / "controllers" / "dog3d_rot_ctrl.txt"),
                       out)
    return out


def test_the_converted_dog_is_a_character_whose_clips_load_replay_and_validate(dog_files):
    """Its toes and fingers are the key bodies and the feet (DeepMimic's EnableFallContact 0); every clip loads
    through the mapping's frame layout, replays Φ exactly, stays inside the joint ranges (spin's tail aside), goes
    into the floor only with its paws, and each gait's paws land and lift (duty factors in their gaits' order)."""
    from amprl.character import load_character as load
    from amprl.motion import quality
    from amprl.motion.io import load_motion

    c = load(str(dog_files))
    names = [c.body_names[i - 1] for i in c.foot_body_ids]
    assert names == ["left_finger", "right_finger", "left_toe", "right_toe"] and c.num_dof == 58
    assert (c.dof_high > c.dof_low).all()  # unlimited hinges take their actuators' ±180°, not MuJoCo's [0, 0]
    duty = {}
    for clip in DOG_CLIPS:
        m = load_motion(DOG / "motions" / f"dog3d_{clip}.txt", c)
        assert m.qpos.shape[1] == c.nq and m.loop == "wrap" and m.fps == pytest.approx(60, abs=0.01)
        assert quality.replay_feature_error(c, m) <= 1e-5
        violations = quality.joint_limit_violations_deg(c, m)
        assert not violations or (clip == "spin" and set(violations) == {"tail0_x"})
        assert -0.04 < quality.min_foot_height(c, m) < 0  # the clips' paws go 1-3 cm into the floor
        depth, body = quality.floor_penetration(c, m)
        assert depth == pytest.approx(-quality.min_foot_height(c, m), abs=1e-6) and body in names  # the deepest: a paw
        duty[clip] = np.mean(list(quality.foot_contacts(c, m).values()))
        assert all(0 < f < 1 for f in quality.foot_contacts(c, m).values())  # every paw lands and lifts
    assert duty["canter"] < duty["trot"] < duty["pace"]  # a canter has a flight phase; a pace the longest stance


def test_the_dogs_forward_kinematics_equals_mujoco_through_its_attach_frames(dog_files):
    """Our batched FK of the converted dog (58 DoF), over a [4, 5] batch of random poses, equals mj_kinematics, and
    the key-body positions Φ takes are its rows."""
    from amprl import rotations as rot
    from amprl.character import load_character as load

    c = load(str(dog_files))
    rng = np.random.default_rng(0)
    qpos = np.zeros((4, 5, c.nq))
    qpos[..., :3] = rng.normal(size=(4, 5, 3))
    qpos[..., 3:7] = rot.normalize(rng.normal(size=(4, 5, 4)))
    qpos[..., 7:] = rng.uniform(-3, 3, size=(4, 5, c.num_dof))
    xpos, xmat = c.forward_kinematics(qpos[..., :3], qpos[..., 3:7], qpos[..., 7:])
    assert xpos.shape == (4, 5, c.model.nbody, 3) and xmat.shape == (4, 5, c.model.nbody, 3, 3)
    key = c.body_positions(qpos[..., :3], qpos[..., 3:7], qpos[..., 7:], c.key_body_ids)
    np.testing.assert_array_equal(key, xpos[..., c.key_body_ids, :])
    d = mujoco.MjData(c.model)
    for i, j in np.ndindex(4, 5):
        d.qpos[:] = qpos[i, j]
        mujoco.mj_kinematics(c.model, d)
        np.testing.assert_allclose(xpos[i, j], d.xpos, atol=1e-12)
        np.testing.assert_allclose(xmat[i, j].reshape(-1, 9), d.xmat, atol=1e-12)


def test_motions_inspect_takes_the_converted_character_and_names_a_bad_one(dog_files, tmp_path):
    clip = str(DOG / "motions" / "dog3d_trot.txt")
    r = subprocess.run([sys.executable, "-m", "amprl.cli.main", "motions", "inspect", "--json", "--character",
                        str(dog_files), clip], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["frames"] == 32
    bare = tmp_path / "bare.xml"
    bare.write_text(dog_files.read_text())  # an MJCF without its mapping
    r = subprocess.run([sys.executable, "-m", "amprl.cli.main", "motions", "inspect", "--character", str(bare), clip],
                       cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 2 and "no mapping file bare.mapping.json" in r.stderr
    r = subprocess.run([sys.executable, "-m", "amprl.cli.main", "motions", "inspect", clip], cwd=REPO,
                       capture_output=True, text=True)  # the humanoid: the dog's 84-number frames are refused
    assert r.returncode == 2 and "84 numbers, expected 44" in r.stderr


def test_the_dog_trains_evaluates_and_exports_through_character_name(dog_files, tmp_path):
    """`character.name` = a converted MJCF reaches the env, the networks' sizes, the motion library and eval."""
    from amprl.config import Config
    from amprl.eval import evaluate
    from amprl.export import check_onnx, export_onnx
    from amprl.train import new_run

    cfg = Config.load(overrides=[f"character.name={dog_files}", f'motion.clips=["{DOG / "motions" / "dog3d_trot.txt"}"]',
                                 "env.num_envs=4", "train.steps_per_iteration=16", "ppo.hidden=[32]", "amp.hidden=[32]",
                                 "amp.replay_size=1000", "amp.batch_size=16", "amp.updates_per_iteration=1"])
    with new_run(cfg, tmp_path / "run") as tr:
        assert (tr.env.obs_dim, tr.env.action_dim, tr.dims.amp_obs_dim) == (343, 58, tr.dims.amp_obs_dim)
        assert tr.env.character.xml_path == dog_files.resolve()
        rows = [tr.train_iteration() for _ in range(2)]
        tr.save()
    assert all(np.isfinite(r["policy_loss"]) for r in rows)
    ev = evaluate(tmp_path / "run", episodes=2)
    assert 0 < ev["pose_error_m"] < 1 and ev["episode_length"] >= 1
    path, obs_dim, action_dim = export_onnx(tmp_path / "run", tmp_path / "p.onnx")
    assert (obs_dim, action_dim) == (343, 58) and check_onnx(tmp_path / "run", path) < 1e-4


def test_a_bad_character_name_is_one_line():
    from amprl.config import Config
    from amprl.errors import ConfigError

    with pytest.raises(ConfigError, match="character.name must be humanoid, deepmimic:dog3d or the path"):
        Config.load(overrides=["character.name=dog"])
    with pytest.raises(ConfigError, match="no MJCF at /nonexistent/dog.xml"):
        Config.load(overrides=["character.name=/nonexistent/dog.xml"])
