"""``env.world_root``: the root's own rotation and velocities in world axes in the policy's observation and in
Φ (the authors' single-clip setting), every other slot as in the heading frame; the library and the env agree."""

import numpy as np
import pytest
import yaml

from amprl import rotations as rot
from amprl.builder import build_env, build_motion_library
from amprl.config import Config
from amprl.env.env import CharacterEnv
from amprl.errors import AmprlError
from tests.conftest import FIXTURES

SPINKICK = FIXTURES / "deepmimic/motions/humanoid3d_spinkick.txt"  # (it turns: its heading is not 0 at most times)


def _env(world_root: bool):
    cfg = Config.load(overrides=["env.num_envs=4", f"env.world_root={str(world_root).lower()}",
                                 f'motion.clips=["{SPINKICK}"]'])
    return build_env(cfg, seed=3)


def test_the_observation_and_phi_differ_from_the_heading_frame_only_in_the_roots_slots():
    heading, world = _env(False), _env(True)
    assert world.world_root and world.motion_lib.world_root and not heading.motion_lib.world_root
    obs_h, info_h = heading.reset(seed=5)
    obs_w, info_w = world.reset(seed=5)  # (the same reset states: the flag draws nothing)
    nb = world.num_bodies
    rot0, lin0, ang0 = 1 + 3 * (nb - 1), 1 + 3 * (nb - 1) + 6 * nb, 1 + 3 * (nb - 1) + 9 * nb
    root_slots = np.r_[rot0 : rot0 + 6, lin0 : lin0 + 3, ang0 : ang0 + 3]
    other = np.setdiff1d(np.arange(obs_h.shape[1]), root_slots)
    np.testing.assert_array_equal(obs_h[:, other], obs_w[:, other])
    assert np.abs(obs_h[:, root_slots] - obs_w[:, root_slots]).max() > 0.05  # (the clip's heading is not 0)
    np.testing.assert_allclose(obs_w[:, rot0 : rot0 + 6], rot.quat_tan_norm(world.xquat[:, 0]), atol=1e-6)
    np.testing.assert_allclose(obs_w[:, ang0 : ang0 + 3], world.cvel[:, 0, :3], atol=1e-5)  # world angular velocity
    phi_h, phi_w = (i["amp_obs"].reshape(4, world.cfg.num_amp_obs_steps, -1) for i in (info_h, info_w))
    np.testing.assert_array_equal(phi_h[..., 0], phi_w[..., 0])
    np.testing.assert_array_equal(phi_h[..., 13:], phi_w[..., 13:])
    assert np.abs(phi_h[..., 1:13] - phi_w[..., 1:13]).max() > 0.05
    np.testing.assert_allclose(phi_w[:, -1], world.amp_features(), atol=1e-5)  # the env's Φ is the library's


def test_a_library_built_for_the_other_frame_is_refused_with_one_line():
    cfg = Config.load(overrides=["env.num_envs=1", "env.world_root=true"])
    lib = build_motion_library(Config.load(overrides=["env.num_envs=1", "env.world_root=false"]))
    with pytest.raises(AmprlError, match=r"world_root=False.*env.world_root=True") as e:
        CharacterEnv(cfg.env, cfg.task, lib, character=lib.character)
    assert "\n" not in str(e.value)


def test_unset_it_is_the_tasks_and_a_run_saved_before_it_existed_keeps_the_heading_frame(tmp_path):
    """Style and tracking see the root in world axes by default (the authors' single-clip controller files), the
    goal tasks the heading frame; the saved config states the resolved value; a config.yaml from before the key
    existed reads as the heading frame it trained with; the gymnasium env resolves it as a Config does."""
    from amprl.config import TASK_WORLD_ROOT
    from amprl.env.gym import AmprlHumanoidEnv

    for task, world in TASK_WORLD_ROOT.items():
        cfg = Config.load(overrides=[f"task.name={task}"])
        assert cfg.env.world_root is world and f"world_root: {str(world).lower()}" in cfg.to_yaml(), task
    assert TASK_WORLD_ROOT["style"] and TASK_WORLD_ROOT["track"] and not TASK_WORLD_ROOT["heading"]
    assert Config.load(overrides=["task.name=heading", "env.world_root=true"]).env.world_root is True
    old = Config().model_dump(mode="json")
    del old["env"]["world_root"]
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(old))
    assert Config.load_run(tmp_path / "config.yaml").env.world_root is False
    assert AmprlHumanoidEnv("style").env.world_root and not AmprlHumanoidEnv("heading").env.world_root
