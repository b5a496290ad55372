"""motion.reference_poses=reachable: the library's clips are poses the character can take, so reset
and the discriminator's reference features agree; clips already inside the ranges are untouched."""

import numpy as np

from amprl.builder import build_motion_library
from amprl.config import Config
from amprl.motion import quality
from tests.conftest import FIXTURES

ROLL = str(FIXTURES / "deepmimic" / "motions" / "humanoid3d_roll.txt")
WALK = str(FIXTURES / "deepmimic" / "motions" / "humanoid3d_walk.txt")


def lib(clip, mode):
    return build_motion_library(Config.load(overrides=[f'motion.clips=["{clip}"]', f"motion.reference_poses={mode}"]))


def test_a_violating_clip_becomes_reachable_with_consistent_velocities(character):
    raw, rch = lib(ROLL, "as_recorded"), lib(ROLL, "reachable")
    m_raw, m = raw.motions[0], rch.motions[0]
    assert max(quality.joint_limit_violations_deg(character, m_raw).values()) > 60
    assert max(quality.joint_limit_violations_deg(character, m).values(), default=0.0) < 1e-9
    dofs = m.qpos[:, 7 : 7 + character.num_dof]
    assert (dofs >= character.dof_low).all() and (dofs <= character.dof_high).all()
    # velocities are those of the clamped poses (a joint held at its limit does not move)
    at_limit = (dofs[1:-1] == character.dof_high) & (dofs[:-2] == character.dof_high) & (dofs[2:] == character.dof_high)
    assert at_limit.any() and np.abs(m.qvel[1:-1, 6:][at_limit]).max() < 1e-9
    assert quality.replay_feature_error(character, m) < 1e-5  # Φ from the simulator = Φ from the library
    rng = np.random.default_rng(0)
    a, b = raw.sample_amp_obs(256, 2, 1 / 30, rng), rch.sample_amp_obs(256, 2, 1 / 30, np.random.default_rng(0))
    assert not np.allclose(a, b)


def test_a_clip_inside_the_ranges_is_left_exactly_as_it_was():
    a, b = lib(WALK, "as_recorded"), lib(WALK, "reachable")
    np.testing.assert_array_equal(a.motions[0].qpos, b.motions[0].qpos)
    np.testing.assert_array_equal(a.motions[0].qvel, b.motions[0].qvel)


def test_eval_can_score_a_reachable_run_against_the_clip_as_recorded(tmp_path):
    """Runs trained with different reference-pose settings are compared on one reference: the override
    gives exactly what the same weights give in a run folder configured that way."""
    import shutil

    import yaml

    from amprl.eval import evaluate
    from amprl.train import new_run

    cfg = Config.load(overrides=[f'motion.clips=["{ROLL}"]', "motion.reference_poses=reachable", "env.num_envs=2",
                                 "ppo.hidden=[32,32]", "amp.hidden=[32]", "env.episode_steps=40"])
    run = tmp_path / "reachable"
    with new_run(cfg, run) as trainer:
        trainer.save()
    twin = tmp_path / "as_recorded"
    shutil.copytree(run, twin)
    c = yaml.safe_load((twin / "config.yaml").read_text())
    c["motion"]["reference_poses"] = "as_recorded"
    (twin / "config.yaml").write_text(yaml.safe_dump(c))
    own = evaluate(run, episodes=2)
    scored = evaluate(run, episodes=2, reference_poses="as_recorded")
    assert scored == evaluate(twin, episodes=2)
    assert scored["pose_error_m"] != own["pose_error_m"]  # roll's out-of-range joints make the references differ
