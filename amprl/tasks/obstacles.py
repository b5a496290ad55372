"""Obstacles (paper §7): a course along +x with gaps, steps and overhead obstructions.

Terrain (procedural, from ``terrain_seed``): the floor plane drops to a pit 2 m down; the course is
20 m-wide box platforms whose tops are the ground. After a 15 m start platform come flat runs of
2–4 m separated by an obstacle: a **gap** (0.3–0.8 m, into the pit), a **step** (the next platform
0.05–0.2 m up or down) or an **overhead bar** (0.5–1 m deep, its underside 1.0–1.3 m above the
ground). The course is 80 m of obstacles then flat.

Goal: a 1-D height map of the ground, 100 samples spaced 0.1 m over the 10 m ahead of the root
along its heading, relative to the root height (m); with ``observe_ceiling`` (default) another
100 samples of the overhead clearance above the root (capped at 3 m).
Reward: the target-heading reward (Eq. 11) with d* fixed along +x and v* = ``course_speed``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from amprl import rotations as rot
from amprl.tasks.base import Task
from amprl.tasks.heading import heading_reward

PIT_DEPTH = 2.0
HALF_WIDTH = 10.0
NUM_SAMPLES = 100
SPACING = 0.1
CEILING_CAP = 3.0
GRID = 0.02  # m, resolution of the height profiles


def generate_course(seed: int, length: float = 80.0):
    """(platforms [(x0, x1, top)], bars [(x0, x1, bottom)]) for a seed; deterministic."""
    rng = np.random.default_rng(seed)
    platforms, bars = [], []
    x, h = 5.0, 0.0
    start = -10.0
    while x < length:
        run = rng.uniform(2.0, 4.0)
        kind = rng.choice(["gap", "step", "bar"])
        end = x + run
        if kind == "gap":
            platforms.append((start, end, h))
            start = end + rng.uniform(0.3, 0.8)
        elif kind == "step":
            platforms.append((start, end, h))
            h = float(np.clip(h + rng.choice([-1, 1]) * rng.uniform(0.05, 0.2), -0.4, 0.6))
            start = end
        else:
            depth = rng.uniform(0.5, 1.0)
            bars.append((end - depth, end, h + rng.uniform(1.0, 1.3)))
        x = end
    platforms.append((start, length + 200.0, h))
    return platforms, bars


class ObstaclesTask(Task):
    name = "obstacles"

    def __init__(self, cfg):
        super().__init__(cfg)
        self.platforms, self.bars = generate_course(cfg.terrain_seed)
        self.goal_dim = NUM_SAMPLES * (2 if cfg.observe_ceiling else 1)
        x0, x1 = -20.0, self.platforms[-1][1]
        self.grid_x = np.arange(x0, x1, GRID)
        self.ground = np.full_like(self.grid_x, -PIT_DEPTH)
        for a, b, top in self.platforms:
            self.ground[(self.grid_x >= a) & (self.grid_x <= b)] = top
        self.ceiling = np.full_like(self.grid_x, np.inf)
        for a, b, bottom in self.bars:
            self.ceiling[(self.grid_x >= a) & (self.grid_x <= b)] = bottom
        self.offsets = (np.arange(NUM_SAMPLES) + 1) * SPACING

    def build(self, spec):
        for g in spec.worldbody.geoms:
            if g.name == "floor":
                g.pos = [0.0, 0.0, -PIT_DEPTH]
        for k, (a, b, top) in enumerate(self.platforms):
            spec.worldbody.add_geom(
                name=f"platform{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[(b - a) / 2, HALF_WIDTH, (top + PIT_DEPTH) / 2], pos=[(a + b) / 2, 0.0, (top - PIT_DEPTH) / 2],
                contype=0, conaffinity=1, rgba=[0.35, 0.38, 0.42, 1])
        for k, (a, b, bottom) in enumerate(self.bars):
            spec.worldbody.add_geom(
                name=f"bar{k}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[(b - a) / 2, HALF_WIDTH, 0.1],
                pos=[(a + b) / 2, 0.0, bottom + 0.1], contype=0, conaffinity=1, rgba=[0.8, 0.5, 0.2, 1])

    def ground_geoms(self, model):
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")]
        ids += [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"platform{k}") for k in range(len(self.platforms))]
        return ids

    def ground_height(self, x):
        return np.interp(x, self.grid_x, self.ground)

    def goal_obs(self, env):
        root = env.qpos[:, :3]
        h = rot.heading_angle(env.qpos[:, 3:7])
        xs = root[:, :1] + np.cos(h)[:, None] * self.offsets[None, :]  # the terrain varies along x only
        ground = self.ground_height(xs) - root[:, 2:3]
        if not self.cfg.observe_ceiling:
            return ground
        ceiling = np.minimum(np.interp(xs, self.grid_x, self.ceiling) - root[:, 2:3], CEILING_CAP)
        return np.concatenate([ground, ceiling], axis=1)

    def reward(self, env):
        d = np.tile([1.0, 0.0], (env.num_envs, 1))
        return heading_reward(d, np.full(env.num_envs, self.cfg.course_speed), env.com_vel, zero_unless_advancing=True)
