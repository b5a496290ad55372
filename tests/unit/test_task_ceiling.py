"""bench/task_ceiling.py: the ideal mover's return, the yardstick a measured task return is read against."""

import sys

import numpy as np
import pytest

from amprl.config import TaskConfig
from tests.conftest import REPO

sys.path.append(str(REPO / "bench"))  # (after the packages: bench/cluster.py must not hide cluster/)
import task_ceiling as tc  # noqa: E402


def ceiling(fn, task, limit, speed, n=256, **cfg):
    return fn(np.random.default_rng(0), n, limit, speed, TaskConfig(name=task, **cfg))


def test_heading_ceiling_is_eq11_at_the_speed_the_mover_can_reach():
    assert ceiling(tc.heading_ceiling, "heading", 300, 5.0) == pytest.approx(1.0)  # v* ≤ 5 m/s: always matched
    v = np.random.default_rng(0).uniform(1.0, 5.0, 256)  # the same draws as the ceiling's
    assert ceiling(tc.heading_ceiling, "heading", 300, 1.0) == pytest.approx(np.mean(np.exp(-0.25 * (v - 1.0) ** 2)))


def test_location_ceiling_rises_with_speed_and_stays_below_one():
    slow, fast = (ceiling(tc.location_ceiling, "location", 300, s) for s in (1.0, 3.0))
    assert 0.3 < slow < fast < 1.0


def test_strike_ceiling_a_longer_episode_and_the_codes_near_targets_leave_more_steps_after_the_hit():
    short, long = (ceiling(tc.strike_ceiling, "strike", limit, 1.0) for limit in (300, 600))
    code = ceiling(tc.strike_ceiling, "strike", 300, 1.0, strike_rule="code")
    assert short < long and short < code
    # a target already within reach: 9 punch steps at 0.6, then 1 for the other 291 of 300
    cfg = TaskConfig(name="strike", target_distance_max=1.0000001)  # the paper's sampler's lower bound is 1 m
    one = tc.strike_ceiling(np.random.default_rng(0), 8, 300, 1.0, cfg, reach=1.5)
    assert one == pytest.approx((9 * 0.6 + 291) / 300)
