"""Dribble (paper Eqs. 13–16): move a soccer ball (radius 0.2 m, 0.43 kg) to a target x*.

Goal (17): x* in the heading frame (2), then the ball's state in the heading frame: position
relative to the root (3), orientation as 6-D tangent-normal (6), linear (3) and angular (3) velocity.
The ball starts 0.7–2 m from the character; x* within ``target_distance_max`` of the ball.
Reward ``0.1 r_cv + 0.1 r_cp + 0.3 r_bv + 0.5 r_bp`` with v* = 1 m/s, horizontal distances:
r_cv = exp(−1.5 max(0, v* − d_ball·ẋ_com)²), r_cp = exp(−0.5 ‖x_ball − x_com‖²),
r_bv = exp(−max(0, v* − d*·ẋ_ball)²), r_bp = exp(−0.5 ‖x* − x_ball‖²) — the *ball*-position form
of the bp term (the paper's Eq. 17 writes x_com, a typo per its own text and code).
``task.dribble_rule=code``: the authors' form instead: r_bp = exp(−0.5 ‖x* − x_ball‖) (un-squared, so a ball
5 m away still pays 0.08 and a step towards the target is worth something), and all four terms 1 on
success (ball within ``dribble_success_distance`` of x*, CoM within 2 m of the ball).
"""

from __future__ import annotations

import mujoco
import numpy as np

from amprl import rotations as rot
from amprl.tasks.base import Task, heading_frame, to_local_xy
from amprl.tasks.location import sample_in_disc

BALL_RADIUS = 0.2
BALL_MASS = 0.43
TARGET_SPEED = 1.0
SUCCESS_COM_BALL_DISTANCE = 2.0  # m: the code rule's success also needs the CoM this near the ball [code]


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)


def dribble_reward(root_xy, com_xy, com_vel, ball_xy, ball_vel, target_xy, v_star=TARGET_SPEED, rule="paper",
                   success_distance=0.5):
    """r_G and its four terms. ``rule="code"``: the authors' r_bp on the un-squared distance, and every term 1
    while the ball is within ``success_distance`` of the target with the CoM within 2 m of the ball."""
    d_ball = _unit(ball_xy - root_xy)
    d_star = _unit(target_xy - ball_xy)
    r_cv = np.exp(-1.5 * np.maximum(0.0, v_star - np.einsum("ni,ni->n", d_ball, com_vel[:, :2])) ** 2)
    com_ball = np.sum((ball_xy - com_xy) ** 2, axis=1)
    r_cp = np.exp(-0.5 * com_ball)
    r_bv = np.exp(-np.maximum(0.0, v_star - np.einsum("ni,ni->n", d_star, ball_vel[:, :2])) ** 2)
    ball_target = np.sum((target_xy - ball_xy) ** 2, axis=1)
    r_bp = np.exp(-0.5 * (np.sqrt(ball_target) if rule == "code" else ball_target))
    if rule == "code":
        success = (ball_target < success_distance**2) & (com_ball < SUCCESS_COM_BALL_DISTANCE**2)
        r_cv, r_cp, r_bv, r_bp = (np.where(success, 1.0, r) for r in (r_cv, r_cp, r_bv, r_bp))
    return 0.1 * r_cv + 0.1 * r_cp + 0.3 * r_bv + 0.5 * r_bp, (r_cv, r_cp, r_bv, r_bp)


class DribbleTask(Task):
    name = "dribble"
    goal_dim = 17

    def build(self, spec):
        ball = spec.worldbody.add_body(name="ball", pos=[2.0, 0.0, BALL_RADIUS])
        ball.add_freejoint(name="ball_root")
        ball.add_geom(name="ball", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[BALL_RADIUS, 0, 0], mass=BALL_MASS,
                      contype=1, conaffinity=1, condim=6, friction=[0.6, 0.01, 0.002], rgba=[0.95, 0.95, 0.95, 1])
        marker = spec.worldbody.add_body(name="dribble_target", mocap=True, pos=[5.0, 0.0, 0.0])
        marker.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.5, 0.01, 0], contype=0, conaffinity=0,
                        rgba=[0.9, 0.3, 0.2, 0.6])

    def bind(self, env):
        m = env.model
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "ball_root")
        self.qadr, self.vadr = m.jnt_qposadr[j], m.jnt_dofadr[j]
        self.mocap = m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "dribble_target")]
        self.target = np.zeros((env.num_envs, 2))

    def ball_pos(self, env):
        return env.qpos[:, self.qadr : self.qadr + 3]

    def ball_vel(self, env):
        return env.qvel[:, self.vadr : self.vadr + 3]

    def reset(self, env, ids):
        root = env.qpos[ids, :2]
        ball = sample_in_disc(env.rng, root, 2.0, lo=0.7)
        self.target[ids] = sample_in_disc(env.rng, ball, self.cfg.target_distance_max)
        for k, i in enumerate(ids):
            d = env.datas[i]
            d.qpos[self.qadr : self.qadr + 7] = [ball[k, 0], ball[k, 1], BALL_RADIUS, 1, 0, 0, 0]
            d.qvel[self.vadr : self.vadr + 6] = 0.0
            d.mocap_pos[self.mocap] = [self.target[ids][k, 0], self.target[ids][k, 1], 0.0]

    def goal_obs(self, env):
        inv_h, root = heading_frame(env)
        q = env.qpos[:, self.qadr + 3 : self.qadr + 7]
        ang_world = rot.rotate(q, env.qvel[:, self.vadr + 3 : self.vadr + 6])
        return np.concatenate([
            to_local_xy(env, self.target),
            rot.rotate(inv_h, self.ball_pos(env) - root),
            rot.quat_tan_norm(rot.mul(inv_h, q)),
            rot.rotate(inv_h, self.ball_vel(env)),
            rot.rotate(inv_h, ang_world),
        ], axis=1)

    def reward(self, env):
        r, _ = dribble_reward(env.qpos[:, :2], env.com[:, :2], env.com_vel, self.ball_pos(env)[:, :2],
                              self.ball_vel(env), self.target, rule=self.cfg.dribble_rule,
                              success_distance=self.cfg.dribble_success_distance)
        return r

    def focus(self, env, i):
        return self.target[i]
