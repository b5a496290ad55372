"""Evaluation of a trained run: deterministic rollouts and the paper's numbers.

* ``episode_length``: mean control steps per episode (time limit ``episode_steps``, also reported).
* ``fall_rate``: fraction of episodes that ended by termination (a fall), not the time limit.
* ``task_return``: mean normalised task return (Σ r_G / episode_steps, see :mod:`amprl.tasks.base`).
* ``style_reward``: mean per-step style reward of the run's discriminator on the policy's transitions.
* ``pose_error_m``: the paper's pose error (Eq. 10): per frame, the mean over the character's 15
  body origins ("joints", root included) of ‖(x_j − x_root) − (x̂_j − x̂_root)‖ in metres, averaged
  along a dynamic-time-warping alignment (Eq. 10 as the DTW cost) of the episode with the reference
  clip played from the time the episode was initialised from, for as long as the episode lasted.
* ``pose_error_horizon_m``: the same error over a fixed window, the first ``horizon_steps`` control
  steps of every episode, whether or not it fell: after a fall the character goes on being simulated
  (the policy still acting, the episode's other numbers no longer counting) and its pose on the
  ground is compared like any other. Policies that fall at different times are then scored over the
  same stretch, which ``pose_error_m`` (over each episode's own length) does not do.
* ``pose_error_heading_free_m``: ``pose_error_m`` with each frame's positions (simulated and reference) taken in
  its own root's heading frame, so that a character that turns away from the clip's direction over an episode
  is not charged for it (Eq. 10 as the paper writes it, world axes, is; the paper states no rotation alignment).
  What part of ``pose_error_m`` is heading drift is the difference of the two.
* ``nearest_pose_m``: a style measure that needs no reference timing and no discriminator (tasks,
  where the character does not follow one clip): each simulated frame until the episode ended
  against the nearest recorded frame of any clip of the dataset, with Eq. 10's cost on body positions
  relative to the root *in its heading frame* (the task turns the character; the clips face their
  own way), averaged over frames. 0 when every pose the character takes is a pose of the dataset.
* ``still_task_return``: the normalised task return of a character that stays at rest where each of
  the same episodes began (:func:`still_task_return`), goals drawn and resampled as in training. What
  a task return above it is worth: a character that only stays up scores it (heading with v* = 1 m/s:
  exp(−0.25) = 0.78 per step; with v* ~ U[1, 5]: about 0.21).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch

from amprl import rotations as rot
from amprl.algo.amp import style_reward
from amprl.algo.rollout import policy_actor, run_policy
from amprl.builder import load_trained_run


def root_relative(xpos: np.ndarray) -> np.ndarray:
    """``[T, B, 3]`` body positions → positions relative to the root (body 0)."""
    return xpos - xpos[:, :1, :]


def heading_relative(xpos: np.ndarray, root_quat: np.ndarray) -> np.ndarray:
    """``[..., B, 3]`` body positions (root first), ``[..., 4]`` root quaternions → positions relative
    to the root, rotated into its heading frame (x along the heading, z up)."""
    c, s = rot.heading_cos_sin(root_quat)  # (the policy observation's heading frame, observations.py)
    return rot.unyaw(c[..., None], s[..., None], xpos - xpos[..., :1, :])


def dataset_poses(env) -> np.ndarray:
    """Every recorded frame of every clip of ``env``'s motion library as :func:`heading_relative`
    poses ``[F, B, 3]`` (the world body left out, as in ``env.xpos``)."""
    c = env.character
    poses = []
    for m in env.motion_lib.motions:
        xpos, _ = c.forward_kinematics(m.qpos[:, :3], m.qpos[:, 3:7], m.qpos[:, 7:])
        poses.append(heading_relative(xpos[:, 1:], m.qpos[:, 3:7]))
    return np.concatenate(poses)


def nearest_pose_distance(sim: np.ndarray, data: np.ndarray, chunk: int = 1024) -> np.ndarray:
    """Per simulated pose ``[T, B, 3]``: Eq. 10's cost to the nearest of the ``data`` poses ``[F, B, 3]``."""
    out = np.empty(len(sim))
    for i in range(0, len(sim), chunk):
        out[i : i + chunk] = pose_error_matrix(sim[i : i + chunk], data).min(axis=1)
    return out


def pose_error_matrix(sim_rel: np.ndarray, ref_rel: np.ndarray) -> np.ndarray:
    """Eq. 10 between every simulated and reference frame: ``[T_sim, T_ref]`` metres."""
    return np.linalg.norm(sim_rel[:, None] - ref_rel[None, :], axis=-1).mean(-1)


def dtw_mean_cost(cost: np.ndarray) -> float:
    """Mean cost along the minimum-total-cost monotone alignment path (Sakoe & Chiba DTW)."""
    n, m = cost.shape
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    steps = np.zeros((n + 1, m + 1), dtype=np.int64)
    for i in range(1, n + 1):
        row = cost[i - 1]
        for j in range(1, m + 1):
            a, b, c = acc[i - 1, j - 1], acc[i - 1, j], acc[i, j - 1]
            if a <= b and a <= c:
                acc[i, j], steps[i, j] = row[j - 1] + a, steps[i - 1, j - 1] + 1
            elif b <= c:
                acc[i, j], steps[i, j] = row[j - 1] + b, steps[i - 1, j] + 1
            else:
                acc[i, j], steps[i, j] = row[j - 1] + c, steps[i, j - 1] + 1
    return float(acc[n, m] / steps[n, m])


def reference_body_positions(env, motion_id: int, t0: float, num_frames: int, with_root_quat: bool = False):
    """World body positions ``[num_frames, B, 3]`` of a clip from ``t0`` at the control step (and, with
    ``with_root_quat``, its root orientations ``[num_frames, 4]``)."""
    c = env.character
    times = t0 + np.arange(num_frames) * env.dt
    qpos, _ = env.motion_lib.motions[motion_id].qpos_qvel_at(times)
    xpos, _ = c.forward_kinematics(qpos[:, :3], qpos[:, 3:7], qpos[:, 7:])
    return (xpos[:, 1:], qpos[:, 3:7]) if with_root_quat else xpos[:, 1:]


def still_task_return(env, seed: int, rounds: int = 8) -> float:
    """Mean normalised task return of characters held at rest in their reset states for a whole time limit
    (``rounds`` resets of all of ``env``'s envs): no physics, the task's goal timers and reward only,
    nothing falls. Several rounds, because one goal draw per env leaves a spread of ±0.03 (heading)."""
    returns = []
    for k in range(rounds):
        env.reset(seed=seed + k)
        for i in range(env.num_envs):
            env.set_state(i, env.datas[i].qpos.copy(), np.zeros(env.model.nv))
        total = np.zeros(env.num_envs)
        for _ in range(env.time_limit):
            env.task.post_step(env)
            total += env.task.reward(env)
        returns.append(total / env.time_limit)
    return float(np.mean(returns))


@dataclasses.dataclass
class _Batch:
    """One batch of evaluation episodes played to their ends: per env its trajectory, how it ended, its sums."""

    traj: np.ndarray  # [N, T+1, B, 3] body positions
    quats: np.ndarray  # [N, T+1, 4] root orientations
    start: tuple[np.ndarray, np.ndarray]  # (clip id, clip time) of each env's reset
    ended_at: np.ndarray
    fell: np.ndarray
    task_return: np.ndarray
    style_sum: np.ndarray
    nearest: np.ndarray  # each counted env's nearest-dataset-pose distance per step, until its episode ended


def _play(env, act, disc, cfg, obs, counted: np.ndarray, horizon: int, dataset) -> _Batch:
    """Every env's episode from ``obs`` until all ended (and at least ``horizon`` steps were played)."""
    n = env.num_envs
    active = np.ones(n, dtype=bool)
    traj, quats = [env.xpos.copy()], [env.qpos[:, 3:7].copy()]
    style_sum, ret = np.zeros(n), np.zeros(n)
    start = (env.reset_motion_id.copy(), env.reset_time.copy())
    ended_at = np.full(n, env.cfg.episode_steps)
    fell = np.zeros(n, dtype=bool)
    near = [heading_relative(env.xpos, env.qpos[:, 3:7])[counted]]
    for t, step in enumerate(run_policy(env, act, obs, env.cfg.episode_steps)):
        rs = style_reward(disc, torch.from_numpy(step.info["amp_obs"]), cfg.amp).numpy()
        style_sum += np.where(active, rs, 0.0)
        ret += np.where(active, step.reward, 0.0)
        traj.append(env.xpos.copy())
        quats.append(env.qpos[:, 3:7].copy())
        near.append(heading_relative(env.xpos, env.qpos[:, 3:7])[active & counted])  # until its episode ends
        newly = active & (step.terminated | step.truncated)
        ended_at[newly] = t + 1
        fell[newly] = step.terminated[newly]
        active &= ~newly
        if not active.any() and t + 1 >= horizon:
            break
    return _Batch(np.stack(traj, axis=1), np.stack(quats, axis=1), start, ended_at, fell, ret, style_sum,
                  nearest_pose_distance(np.concatenate(near), dataset))


def _pose_errors(env, b: _Batch, i: int, horizon: int) -> tuple[float, float, float] | None:
    """Env ``i``'s (whole-episode, first-``horizon``-steps, heading-free) DTW pose errors; None off a clip."""
    L, mid = int(b.ended_at[i]), int(b.start[0][i])
    if mid < 0:
        return None
    T = max(L, horizon) + 1  # one cost matrix; the episode's and the window's are its corners
    ref_x, ref_q = reference_body_positions(env, mid, float(b.start[1][i]), T, with_root_quat=True)
    cost = pose_error_matrix(root_relative(b.traj[i, :T]), root_relative(ref_x))
    turned = pose_error_matrix(heading_relative(b.traj[i, : L + 1], b.quats[i, : L + 1]),
                               heading_relative(ref_x[: L + 1], ref_q[: L + 1]))
    return dtw_mean_cost(cost[: L + 1, : L + 1]), dtw_mean_cost(cost[: horizon + 1, : horizon + 1]), dtw_mean_cost(turned)


@torch.no_grad()
def evaluate(run_dir: str | Path, episodes: int = 16, max_steps: int | None = None, seed: int = 1234,
             policy_override=None, horizon: int = 60) -> dict:
    """Run ``episodes`` deterministic episodes (RSI starts) of the run's policy; see module docstring.

    ``policy_override``: a function obs → actions used instead of the run's policy (baselines)."""
    n = min(episodes, 32)
    run = load_trained_run(run_dir, num_envs=n, seed=seed, episode_steps=max_steps)
    cfg, env, disc = run.cfg, run.env, run.disc
    env.auto_reset = False
    act = policy_actor(run.policy, deterministic=True)
    if policy_override is not None:
        act = lambda o: (policy_override(o), None)  # noqa: E731
    horizon = min(horizon, env.cfg.episode_steps)
    lengths, falls, task_returns, styles, errors = [], [], [], [], []
    dataset, nearest = dataset_poses(env), []
    done_total, batch = 0, 0
    while done_total < episodes:
        obs, _ = env.reset(seed=seed + batch)
        batch += 1
        counted = np.zeros(n, dtype=bool)
        counted[: episodes - done_total] = True  # (the envs of this batch whose episodes are reported)
        b = _play(env, act, disc, cfg, obs, counted, horizon, dataset)
        nearest.append(b.nearest)
        for i in range(min(n, episodes - done_total)):
            L = int(b.ended_at[i])
            lengths.append(L)
            falls.append(bool(b.fell[i]))
            task_returns.append(b.task_return[i] / env.cfg.episode_steps)
            styles.append(b.style_sum[i] / L)
            errors.append(_pose_errors(env, b, i, horizon))
            done_total += 1
    errors = np.array([e for e in errors if e is not None]).reshape(-1, 3)
    mean = lambda k: float(np.mean(errors[:, k])) if len(errors) else float("nan")  # noqa: E731
    return {
        "episode_length": float(np.mean(lengths)),
        "fall_rate": float(np.mean(falls)),
        "task_return": float(np.mean(task_returns)),
        "style_reward": float(np.mean(styles)),
        "pose_error_m": mean(0),
        "pose_error_horizon_m": mean(1),
        "pose_error_heading_free_m": mean(2),
        "horizon_steps": horizon,
        "episode_steps": env.cfg.episode_steps,
        "nearest_pose_m": float(np.mean(np.concatenate(nearest))),
        "still_task_return": still_task_return(env, seed),
    }
