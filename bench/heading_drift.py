"""How far a trained policy's heading turns away from its clip's over 20-s episodes (deterministic, RSI starts).

    python bench/heading_drift.py RUN [--episodes 8] [--steps 600]

Prints, every 100 control steps, the mean and largest |heading − clip's heading| over the episodes and the
mean task reward (a tracking run's imitation reward). Eq. 10 in world axes counts this drift as pose error;
``amprl eval``'s ``pose_error_heading_free_m`` does not.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from amprl import rotations as rot
from amprl.algo.rollout import policy_actor, run_policy
from amprl.builder import load_trained_run


@torch.no_grad()
def heading_drift(run_dir: str, episodes: int = 8, steps: int = 600, every: int = 100) -> list[dict]:
    run = load_trained_run(run_dir, num_envs=episodes, seed=1234, episode_steps=steps)
    env = run.env
    env.auto_reset = False
    obs, _ = env.reset(seed=1234)
    mid, t0 = np.maximum(env.reset_motion_id, 0), env.reset_time.copy()
    rows = []
    for t, _ in enumerate(run_policy(env, policy_actor(run.policy, deterministic=True), obs, steps)):
        if (t + 1) % every:
            continue
        ref, _ = env.motion_lib.qpos_qvel(mid, t0 + (t + 1) * env.dt)
        d = rot.heading_angle(env.qpos[:, 3:7]) - rot.heading_angle(ref[:, 3:7])
        d = np.degrees(np.abs((d + np.pi) % (2 * np.pi) - np.pi))
        rows.append({"step": t + 1, "mean_deg": float(d.mean()), "max_deg": float(d.max()),
                     "task_reward": float(env.task.reward(env).mean())})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--steps", type=int, default=600)
    a = ap.parse_args()
    for r in heading_drift(a.run, a.episodes, a.steps):
        print(f"step {r['step']}: |heading - clip's| mean {r['mean_deg']:.1f}°, max {r['max_deg']:.1f}°, "
              f"task reward {r['task_reward']:.3f}")


if __name__ == "__main__":
    main()
