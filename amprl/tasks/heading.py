"""Target heading (paper Eq. 11): move along direction d* at speed v*.

Goal (3): d* in the heading frame (x, y) and v* (m/s). v* ~ U[speed_min, speed_max] (paper [1, 5]);
d* a uniformly random direction; both re-sampled after a random number of control steps.
Reward: ``exp(-0.25 (v* − d*·ẋ_com)²)`` with ẋ_com the character's centre-of-mass velocity, and 0 while
the character does not advance along d* (the authors' code; Eq. 11 as written gives a character at rest
exp(−0.25 v*²), 0.78 at v* = 1 m/s, and a Zombie policy learned to stand: docs/experiments/paper-tasks.md).
"""

from __future__ import annotations

import numpy as np

from amprl.tasks.base import ResampledGoalTask, arrow_marker, to_local_xy


def heading_reward(direction_xy: np.ndarray, speed: np.ndarray, com_vel: np.ndarray,
                   zero_unless_advancing: bool = False) -> np.ndarray:
    """Eq. 11; ``zero_unless_advancing``: 0 where the CoM does not move along d* (speed along it ≤ 0), as
    the authors' code does, so that standing still earns nothing instead of exp(−0.25 v*²)."""
    along = np.einsum("ni,ni->n", direction_xy, com_vel[:, :2])
    r = np.exp(-0.25 * (speed - along) ** 2)
    return np.where(along > 0, r, 0.0) if zero_unless_advancing else r


class HeadingTask(ResampledGoalTask):
    name = "heading"
    goal_dim = 3

    def bind(self, env):
        super().bind(env)
        n = env.num_envs
        self.direction = np.tile([1.0, 0.0], (n, 1))  # world xy, unit
        self.speed = np.ones(n)

    def sample_goal(self, env, ids):
        theta = env.rng.uniform(-np.pi, np.pi, len(ids))
        self.direction[ids] = np.stack([np.cos(theta), np.sin(theta)], axis=1)
        self.speed[ids] = env.rng.uniform(self.cfg.speed_min, self.cfg.speed_max, len(ids))

    def goal_obs(self, env):
        local = to_local_xy(env, env.qpos[:, :2] + self.direction)
        return np.concatenate([local, self.speed[:, None]], axis=1)

    def reward(self, env):
        return heading_reward(self.direction, self.speed, env.com_vel, zero_unless_advancing=True)

    def markers(self, env, i):
        """An arrow on the ground from under the root along d*, 0.4 m per m/s of v*."""
        start = np.array([env.qpos[i, 0], env.qpos[i, 1], 0.05])
        return [arrow_marker(start, self.direction[i], 0.4 * float(self.speed[i]), (0.2, 0.85, 0.3, 1.0))]
