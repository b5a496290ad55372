"""Strike (paper Eq. 18): hit a target on a stand with an end effector (default: right hand).

Goal (4): the target's position relative to the root in the heading frame (3) and h_t (1 once hit).
The target is a kinematic (mocap) body 1–``target_distance_max`` m away, 0.9–1.3 m high; it does not
collide, the hit is geometric: the effector within ``hit_radius`` (0.2 m) of the target moving at
≥ ``hit_speed`` (1.5 m/s) towards it. Reward:

* 1 for every step from the hit on;
* ``0.3 r_near + 0.3`` while the root is within ``near_distance`` (1.375 m, horizontal), with
  ``r_near = 0.2 exp(−2 ‖x* − x_eff‖²) + 0.8 clip(⅔ d*·ẋ_eff, 0, 1)``, d* the horizontal unit
  vector root→target;
* ``0.3 r_far`` otherwise. The paper only says r_far is "similar to Eq. 12"; ours is Eq. 12 with the
  distance measured to the near boundary, so the reward is continuous there:
  ``r_far = 0.7 exp(−0.5 max(0, ‖x* − x_root‖ − near)²) + 0.3 exp(−max(0, 1 − d*·ẋ_com)²)``.

``task.strike_rule=code``: the authors' SceneStrikeAMP instead (AMP-paper-facts §1.4). Targets: with
probability 0.6 near (0.6–1.1 m away, within 0.5 rad of the character's heading), otherwise far (a distance
uniform in 0.6 m–``target_distance_max``, any direction), all 1.2–1.4 m high. A hit is the effector within
``hit_radius`` moving at ≥ ``hit_speed`` along the horizontal root→target direction (not towards the
target's centre). r_near's speed term is ``clip(d*·ẋ_eff / hit_speed, 0, 1)²``; r_far's speed term is
``exp(−4 max(0, 1 − d*·ẋ_com)²)``, 0 while the CoM moves away.
"""

from __future__ import annotations

import mujoco
import numpy as np

from amprl import rotations as rot
from amprl.errors import ConfigError
from amprl.tasks.base import Task, heading_frame
from amprl.tasks.location import sample_in_disc


# the authors' target placement (SceneStrikeAMP: tar_far_prob 0.4, target_min/max): m, rad
CODE_NEAR_PROB, CODE_NEAR_DISTANCE, CODE_NEAR_ANGLE = 0.6, (0.6, 1.1), 0.5
CODE_HEIGHT, PAPER_HEIGHT = (1.2, 1.4), (0.9, 1.3)


def _approach_dir(target, root_xy):
    """(horizontal unit vector root→target, horizontal distance)."""
    delta = target[:, :2] - root_xy
    dist = np.linalg.norm(delta, axis=1)
    return delta / np.maximum(dist, 1e-9)[:, None], dist


def strike_reward(hit, root_xy, com_vel, target, eff_pos, eff_vel, near_distance, approach_speed=1.0,
                  rule="paper", hit_speed=1.5):
    d_star, dist = _approach_dir(target, root_xy)
    eff_along = np.einsum("ni,ni->n", d_star, eff_vel[:, :2])
    along = np.einsum("ni,ni->n", d_star, com_vel[:, :2])
    lag = np.maximum(0.0, approach_speed - along)
    if rule == "code":
        speed_term = np.clip(eff_along / hit_speed, 0.0, 1.0) ** 2
        r_far_vel = np.where(along < 0.0, 0.0, np.exp(-4.0 * lag ** 2))
    else:  # Eq. 18's 2/3, whatever hit_speed is
        speed_term, r_far_vel = np.clip((2.0 / 3.0) * eff_along, 0.0, 1.0), np.exp(-(lag ** 2))
    r_near = 0.2 * np.exp(-2.0 * np.sum((target - eff_pos) ** 2, axis=1)) + 0.8 * speed_term
    r_far = 0.7 * np.exp(-0.5 * np.maximum(0.0, dist - near_distance) ** 2) + 0.3 * r_far_vel
    return np.where(hit, 1.0, np.where(dist < near_distance, 0.3 * r_near + 0.3, 0.3 * r_far))


def hit_speed_along(target, eff_pos, eff_vel, root_xy=None):
    """The effector's speed in the direction a hit is measured in: towards the target's centre, or, given
    ``root_xy`` (the code's rule), along the horizontal root→target direction."""
    if root_xy is None:
        delta = target - eff_pos
        direction = delta / np.maximum(np.linalg.norm(delta, axis=1), 1e-9)[:, None]
    else:
        d_star, _ = _approach_dir(target, root_xy)
        direction = np.concatenate([d_star, np.zeros((len(d_star), 1))], axis=1)
    return np.einsum("ni,ni->n", direction, eff_vel)


def is_hit(target, eff_pos, eff_vel, radius, speed, root_xy=None):
    """Effector within ``radius`` of the target moving at ≥ ``speed`` (:func:`hit_speed_along`)."""
    dist = np.linalg.norm(target - eff_pos, axis=1)
    return (dist < radius) & (hit_speed_along(target, eff_pos, eff_vel, root_xy) >= speed)


def sample_targets(rng, root_xy, heading, rule, distance_max):
    """Target positions [N, 3] for characters at ``root_xy`` facing ``heading`` (rad), under ``rule``."""
    n = len(root_xy)
    if rule == "paper":
        xy = sample_in_disc(rng, root_xy, distance_max, lo=1.0)
        return np.concatenate([xy, rng.uniform(*PAPER_HEIGHT, n)[:, None]], axis=1)
    near = rng.uniform(size=n) < CODE_NEAR_PROB
    dist = np.where(near, rng.uniform(*CODE_NEAR_DISTANCE, n), rng.uniform(CODE_NEAR_DISTANCE[0], distance_max, n))
    angle = np.where(near, heading + rng.uniform(-CODE_NEAR_ANGLE, CODE_NEAR_ANGLE, n), rng.uniform(-np.pi, np.pi, n))
    xy = root_xy + dist[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return np.concatenate([xy, rng.uniform(*CODE_HEIGHT, n)[:, None]], axis=1)


class StrikeTask(Task):
    name = "strike"
    goal_dim = 4

    def build(self, spec):
        t = spec.worldbody.add_body(name="strike_target", mocap=True, pos=[3.0, 0.0, 1.1])
        t.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.12, 0, 0], contype=0, conaffinity=0, rgba=[0.9, 0.2, 0.2, 1])
        t.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.03, 0.55, 0], pos=[0, 0, -0.55], contype=0,
                   conaffinity=0, rgba=[0.5, 0.5, 0.5, 1])

    def bind(self, env):
        m = env.model
        self.eff = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, self.cfg.strike_body) - 1  # index in env.xpos
        if not 0 <= self.eff < env.num_bodies:
            raise ConfigError(f"strike_body '{self.cfg.strike_body}' is not a body of the character")
        self.mocap = m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "strike_target")]
        self.target = np.zeros((env.num_envs, 3))
        self.hit = np.zeros(env.num_envs, dtype=bool)

    def reset(self, env, ids):
        self.target[ids] = sample_targets(env.rng, env.qpos[ids, :2], rot.heading_angle(env.qpos[ids, 3:7]),
                                          self.cfg.strike_rule, self.cfg.target_distance_max)
        self.hit[ids] = False
        for i in ids:
            env.datas[i].mocap_pos[self.mocap] = self.target[i]

    def effector(self, env):
        pos = env.xpos[:, self.eff]
        vel = env.body_linear_velocity([self.eff + 1])[:, 0]
        return pos, vel

    def post_step(self, env):
        pos, vel = self.effector(env)
        self.hit |= is_hit(self.target, pos, vel, self.cfg.hit_radius, self.cfg.hit_speed, self.hit_root(env))

    def hit_root(self, env):
        """The root positions the hit rule measures from (the code's rule), or None (the paper's)."""
        return env.qpos[:, :2] if self.cfg.strike_rule == "code" else None

    def goal_obs(self, env):
        inv_h, root = heading_frame(env)
        return np.concatenate([rot.rotate(inv_h, self.target - root), self.hit[:, None].astype(np.float64)], axis=1)

    def reward(self, env):
        pos, vel = self.effector(env)
        return strike_reward(self.hit, env.qpos[:, :2], env.com_vel, self.target, pos, vel, self.cfg.near_distance,
                             rule=self.cfg.strike_rule, hit_speed=self.cfg.hit_speed)

    def focus(self, env, i):
        return self.target[i]
