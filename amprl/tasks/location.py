"""Target location (paper Eq. 12): reach x*, moving towards it at least at v* = 1 m/s.

Goal (2): x* in the heading frame (x, y). x* is placed uniformly within ``target_distance_max``
(10 m) of the root and re-sampled after a random number of control steps.
Reward: ``0.7 exp(−0.5 ‖x* − x_root‖²) + 0.3 exp(−max(0, v* − d*·ẋ_com)²)``, horizontal; within
0.5 m of the target the velocity term is 1 (d* is undefined there; as the authors' code does).
"""

from __future__ import annotations

import mujoco
import numpy as np

from amprl.tasks.base import Marker, ResampledGoalTask, to_local_xy

ARRIVED_DISTANCE = 0.5  # m


def location_reward(target_xy, root_xy, com_vel, min_speed):
    delta = target_xy - root_xy
    dist = np.linalg.norm(delta, axis=1)
    d_star = delta / np.maximum(dist, 1e-9)[:, None]
    along = np.einsum("ni,ni->n", d_star, com_vel[:, :2])
    vel_term = np.where(dist < ARRIVED_DISTANCE, 1.0, np.exp(-np.maximum(0.0, min_speed - along) ** 2))
    return 0.7 * np.exp(-0.5 * dist**2) + 0.3 * vel_term


def sample_in_disc(rng, centre_xy, radius, lo=0.0):
    n = len(centre_xy)
    r = np.sqrt(rng.uniform((lo / radius) ** 2, 1.0, n)) * radius
    a = rng.uniform(-np.pi, np.pi, n)
    return centre_xy + np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


class LocationTask(ResampledGoalTask):
    name = "location"
    goal_dim = 2

    def bind(self, env):
        super().bind(env)
        self.target = np.zeros((env.num_envs, 2))

    def sample_goal(self, env, ids):
        self.target[ids] = sample_in_disc(env.rng, env.qpos[ids, :2], self.cfg.target_distance_max)

    def goal_obs(self, env):
        return to_local_xy(env, self.target)

    def reward(self, env):
        return location_reward(self.target, env.qpos[:, :2], env.com_vel, self.cfg.location_speed)

    def markers(self, env, i):
        """A red disc on the ground at x*, the size of the 0.5 m 'arrived' radius."""
        pos = np.array([self.target[i, 0], self.target[i, 1], 0.01])
        return [Marker(int(mujoco.mjtGeom.mjGEOM_CYLINDER), (ARRIVED_DISTANCE, 0.01, 0.0), pos, np.eye(3),
                       (0.9, 0.2, 0.2, 0.8))]

    def focus(self, env, i):
        return self.target[i]
