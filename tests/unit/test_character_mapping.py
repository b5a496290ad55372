"""A character of the user's own: an MJCF written by hand and the mapping file beside it (docs/characters.md,
"Your own character"). Its clips load through the mapping (quaternion and angle conventions, the revolute sign),
it trains, and each mistake a hand-written mapping can hold is one line that names it."""

import copy
import json
import subprocess
import sys

import numpy as np
import pytest

from amprl.character.character import spec_from_mapping
from amprl.errors import CharacterError
from tests.conftest import REPO

# A two-legged walker: a pelvis (free joint), per side a hip (three hinges), a knee (one hinge about +y) and a
# foot welded to the shin (a DeepMimic "fixed" joint: a body without hinges).
LEG = """
      <body name="{s}_thigh" pos="0 {y} -0.05">
        <joint name="{s}_hip_x" axis="1 0 0" range="-1 1"/><joint name="{s}_hip_y" axis="0 1 0" range="-2 1"/>
        <joint name="{s}_hip_z" axis="0 0 1" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.05" mass="4"/>
        <body name="{s}_shin" pos="0 0 -0.4">
          <joint name="{s}_knee" axis="0 1 0" range="0 2.5"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.04" mass="3"/>
          <body name="{s}_foot" pos="0 0 -0.42"><geom type="box" size="0.1 0.05 0.02" mass="1"/></body>
        </body>
      </body>"""
MJCF = """<mujoco model="walker">
  <option timestep="0.004166666666666667"/>
  <default><joint type="hinge" armature="0.02"/><geom contype="1" conaffinity="0"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="0" conaffinity="1"/>
    <body name="pelvis" pos="0 0 0.9"><freejoint name="root"/>
      <geom type="box" size="0.1 0.15 0.05" mass="10"/>{legs}
    </body>
  </worldbody>
  <actuator>{acts}</actuator>
</mujoco>"""
HINGES = [f"{s}_{j}" for s in ("right", "left") for j in ("hip_x", "hip_y", "hip_z", "knee")]


def mapping() -> dict:
    joints, col = [], 8
    for s in ("right", "left"):
        joints.append({"name": f"{s}_hip", "body": f"{s}_thigh", "type": "spherical", "columns": list(range(col, col + 4)),
                       "hinges": [f"{s}_hip_x", f"{s}_hip_y", f"{s}_hip_z"], "diff_weight": 0.5})
        joints.append({"name": f"{s}_knee", "body": f"{s}_shin", "type": "revolute", "columns": [col + 4], "sign": -1,
                       "diff_weight": 0.3})
        joints.append({"name": f"{s}_ankle", "body": f"{s}_foot", "type": "fixed", "columns": [], "diff_weight": 0.0})
        col += 5
    return {"format": "amprl-deepmimic-mapping", "version": 1, "frame_size": col,
            "root": {"body": "pelvis", "diff_weight": 1.0}, "joints": joints,
            "end_effectors": ["right_foot", "left_foot"],
            "fall_contact_bodies": ["pelvis", "right_thigh", "left_thigh", "right_shin", "left_shin"]}


def write(tmp_path, m: dict, mjcf: str | None = None):
    xml = tmp_path / "walker.xml"
    legs = "".join(LEG.format(s=s, y=y) for s, y in (("right", -0.1), ("left", 0.1)))
    acts = "".join(f'<position joint="{h}" kp="300" kv="30" forcerange="-150 150"/>' for h in HINGES)
    xml.write_text(mjcf or MJCF.format(legs=legs, acts=acts))
    (tmp_path / "walker.mapping.json").write_text(json.dumps(m))
    return xml


def clip(tmp_path, frames: int = 40):
    """A DeepMimic-format clip (Y up): the right hip turning about DeepMimic's x, the knees bending."""
    t = np.arange(frames) / 30
    rows = []
    for k in range(frames):
        hip = 0.4 * np.sin(2 * np.pi * t[k])
        knee = 0.5 + 0.4 * np.sin(2 * np.pi * t[k])
        right = [np.cos(hip / 2), np.sin(hip / 2), 0, 0]
        rows.append([1 / 30, 0.05 * k, 0.9, 0, 1, 0, 0, 0, *right, knee, 1, 0, 0, 0, 0.3])
    path = tmp_path / "walker_walk.txt"
    path.write_text(json.dumps({"Loop": "wrap", "Frames": rows}))
    return path, t


def test_a_hand_written_character_loads_its_clips_through_the_mapping_and_trains(tmp_path):
    """DeepMimic's x is ours, its revolute angle θ turns the shin by −θ about our +y (sign −1), the fixed ankle
    takes no column, and the tracking weights are keyed by the model's joint groups."""
    from amprl.character import load_character
    from amprl.config import Config
    from amprl.motion import quality
    from amprl.motion.io import load_motion
    from amprl.train import new_run

    xml = write(tmp_path, mapping())
    c = load_character(str(xml))
    assert c.num_dof == 8 and [c.body_names[i - 1] for i in c.foot_body_ids] == ["right_foot", "left_foot"]
    assert dict(c.spec.joint_weights)["right_hip"] == 0.5 and dict(c.spec.joint_weights)["right_ankle"] == 0.0
    path, t = clip(tmp_path)
    m = load_motion(path, c)
    dof = {n: i for i, n in enumerate(c.dof_names)}
    np.testing.assert_allclose(m.qpos[:, 7 + dof["right_hip_x"]], 0.4 * np.sin(2 * np.pi * t), atol=1e-9)
    np.testing.assert_allclose(m.qpos[:, 7 + dof["right_knee"]], -(0.5 + 0.4 * np.sin(2 * np.pi * t)), atol=1e-9)
    np.testing.assert_allclose(m.qpos[:, 7 + dof["left_knee"]], -0.3, atol=1e-9)
    assert quality.replay_feature_error(c, m) <= 1e-5

    flipped = mapping()
    flipped["joints"][1]["sign"] = 1  # the same clip read as an angle about DeepMimic's −z
    (tmp_path / "walker.mapping.json").write_text(json.dumps(flipped))
    knee = load_motion(path, load_character.__wrapped__(str(xml))).qpos[:, 7 + dof["right_knee"]]
    np.testing.assert_allclose(knee, -m.qpos[:, 7 + dof["right_knee"]], atol=1e-9)

    (tmp_path / "walker.mapping.json").write_text(json.dumps(mapping()))
    cfg = Config.load(overrides=[f"character.name={xml}", f'motion.clips=["{path}"]', "env.num_envs=4",
                                 "train.steps_per_iteration=16", "ppo.hidden=[32]", "amp.hidden=[32]",
                                 "amp.replay_size=1000", "amp.batch_size=16", "amp.updates_per_iteration=1"])
    with new_run(cfg, tmp_path / "run") as tr:
        assert tr.env.action_dim == 8
        rows = [tr.train_iteration() for _ in range(2)]
    assert all(np.isfinite(r["policy_loss"]) for r in rows)


def _edit(path: str, value):
    def apply(m):
        *keys, last = path.split(".")
        node = m
        for k in keys:
            node = node[int(k)] if k.isdigit() else node[k]
        if value is KeyError:
            del node[int(last) if last.isdigit() else last]
        else:
            node[int(last) if last.isdigit() else last] = value
        return m
    return apply


BAD = [
    # (what is wrong, the edit, what the one line names)
    ("a joint the clip names that the model lacks", _edit("joints.1.body", "right_calf"),
     "joint 'right_knee' moves body 'right_calf' is not a body of walker.xml"),
    ("a revolute joint on a three-hinge body", _edit("joints.1.body", "right_thigh"),
     "joint 'right_knee' is revolute (1 hinge(s)), but body 'right_thigh' has 3 in the model"),
    ("a joint given the wrong column count", _edit("joints.0.columns", [8, 9, 10]),
     "joint 'right_hip' is spherical, which takes 4 frame column(s), got 3"),
    ("a frame wider than the joints' DoF", _edit("frame_size", 20), "columns 18-19 belong to no joint"),
    ("a column past the frame", _edit("frame_size", 17), "column 17 is outside a frame of 17 numbers"),
    ("a model body the mapping does not feed", lambda m: {**m, "frame_size": 17, "joints": m["joints"][:4] + m["joints"][5:]},
     "body 'left_shin' has hinges the mapping's joints do not feed"),
    ("a missing field", _edit("end_effectors", KeyError), "end_effectors: Field required"),
    ("a misspelt field", _edit("joints.1.sgn", -1), "joints.1.sgn: Extra inputs are not permitted"),
    ("hinges listed in another order", _edit("joints.0.hinges", ["right_hip_z", "right_hip_y", "right_hip_x"]),
     "joint 'right_hip' lists hinges ['right_hip_z', 'right_hip_y', 'right_hip_x'], body 'right_thigh' has"),
    ("an end effector that is no body", _edit("end_effectors.0", "right_toe"), "end effector 'right_toe' is not a body"),
    ("a root that is not the free joint's body", _edit("root.body", "right_thigh"),
     "root body 'right_thigh' does not carry the model's free joint"),
    ("the root elsewhere in the frame", _edit("root.position_columns", [5, 6, 7]), "root position in columns 1-3"),
    ("a spherical joint on a hingeless body", _edit("joints.0.body", "right_foot"),
     "joint 'right_hip' is spherical (3 hinge(s)), but body 'right_foot' has 0 in the model"),
    ("a revolute sign that is no sign", _edit("joints.1.sign", 2), "joints.1.sign: Input should be -1 or 1"),
]


@pytest.mark.parametrize("what,edit,culprit", BAD, ids=[b[0] for b in BAD])
def test_a_bad_mapping_is_one_line_naming_the_problem(tmp_path, what, edit, culprit):
    xml = write(tmp_path, edit(copy.deepcopy(mapping())))
    with pytest.raises(CharacterError) as e:
        spec_from_mapping(xml)
    assert culprit in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_the_hinge_count_and_axis_are_held_to_the_joint_type(tmp_path):
    """A fixed joint given a hinged body, and a revolute joint on a hinge that is not about y (the clip's angle
    could not turn it): each named against the model."""
    m = mapping()
    m["joints"][1] = {"name": "right_knee", "body": "right_shin", "type": "fixed", "columns": []}
    m["joints"][2] = {"name": "right_ankle", "body": "right_foot", "type": "revolute", "columns": [12]}
    with pytest.raises(CharacterError, match="joint 'right_knee' is fixed \\(0 hinge\\(s\\)\\), but body 'right_shin' has 1"):
        spec_from_mapping(write(tmp_path, m))
    xml = write(tmp_path, mapping())
    xml.write_text(xml.read_text().replace('name="right_knee" axis="0 1 0"', 'name="right_knee" axis="1 0 0"'))
    with pytest.raises(CharacterError, match="revolute joint 'right_knee' turns about DeepMimic's local z, the "
                       "model's y, but hinge 'right_knee' is about \\[1.0, 0.0, 0.0\\]"):
        spec_from_mapping(xml)


def test_the_cli_names_a_bad_mapping_in_one_line(tmp_path):
    m = mapping()
    m["joints"][0]["body"] = "right_femur"
    xml = write(tmp_path, m)
    path, _ = clip(tmp_path)
    r = subprocess.run([sys.executable, "-m", "amprl.cli.main", "motions", "inspect", "--character", str(xml),
                        str(path)], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0, r.stderr
    assert "joint 'right_hip' moves body 'right_femur' is not a body of walker.xml" in r.stderr
