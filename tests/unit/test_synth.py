"""The project's own default walk: deterministic and physically plausible, measured."""

import numpy as np
import pytest

from amprl.motion import quality
from amprl.motion.synth import GaitParams, synth_walk


@pytest.fixture(scope="module")
def walk(character):
    return synth_walk(character=character)


def test_is_deterministic(character, walk):
    again = synth_walk(character=character)
    assert again.qpos.tobytes() == walk.qpos.tobytes()
    assert again.qvel.tobytes() == walk.qvel.tobytes()


def test_stance_foot_slides_at_most_2cm_per_step(character, walk):
    slides = quality.foot_sliding(character, walk)
    assert len(slides) >= 4  # both feet, several steps measured
    assert slides.max() <= 0.02


def test_no_foot_below_the_floor_by_more_than_1cm(character, walk):
    assert quality.min_foot_height(character, walk) >= -0.01


def test_inside_joint_limits(character, walk):
    assert quality.joint_limit_violations_deg(character, walk) == {}


def test_is_a_closed_forward_walk_with_bob_and_sway(walk):
    assert walk.loop == "wrap"
    np.testing.assert_allclose(walk.qpos[-1, 2:], walk.qpos[0, 2:], atol=1e-9)  # seamless cycle
    speed = walk.cycle_offset[0] / walk.length
    assert 0.6 < speed < 1.3  # m/s, a walk
    assert abs(walk.cycle_offset[1]) < 1e-6
    bob = np.ptp(walk.qpos[:, 2])
    sway = np.ptp(walk.qpos[:, 1])
    assert 0.01 < bob < 0.08 and 0.01 < sway < 0.1


def test_swing_foot_clears_the_floor(character, walk):
    low = character.geom_lowest_z(walk.qpos, character.foot_body_ids)
    assert low.max(axis=0).min() > 0.05


def test_parameters_change_the_gait(character):
    slow = synth_walk(GaitParams(step=0.2), character)
    assert slow.cycle_offset[0] < synth_walk(character=character).cycle_offset[0]
