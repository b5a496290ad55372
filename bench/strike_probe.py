"""Where a strike policy's return comes from: does it reach the target, and does it ever hit it?

    python bench/strike_probe.py RUN [--episodes 32] [--seed 1234]

Runs the run's policy deterministically from the same starts as ``amprl eval`` (``--seed``) and prints,
per episode and in summary: the start distance to the target, the first step the root came within
``task.near_distance`` of it, the first step of a hit (``task.hit_radius`` at ``task.hit_speed``), the
closest the effector came to the target, and the effector's best speed towards the target while within
twice the hit radius (in the direction ``task.strike_rule``'s hit measures). A hit is both at once;
this shows which half a policy is missing.
"""

from __future__ import annotations

import argparse

import numpy as np

from amprl.algo.rollout import policy_actor
from amprl.builder import load_trained_run
from amprl.tasks.strike import hit_speed_along


def probe(run_dir: str, episodes: int, seed: int) -> dict:
    run = load_trained_run(run_dir, num_envs=episodes, seed=seed)
    env, task = run.env, run.env.task
    if task.name != "strike":
        raise SystemExit(f"{run_dir}: task is {task.name}, not strike")
    env.auto_reset = False
    act = policy_actor(run.policy, deterministic=True)
    obs, _ = env.reset(seed=seed)
    n = env.num_envs
    start = np.linalg.norm(task.target[:, :2] - env.qpos[:, :2], axis=1)
    near_at, hit_at = np.full(n, -1), np.full(n, -1)
    closest, best_speed = np.full(n, np.inf), np.full(n, -np.inf)
    active = np.ones(n, dtype=bool)
    for t in range(env.cfg.episode_steps):
        obs, _, term, trunc, _ = env.step(np.asarray(act(obs)[0]))
        pos, vel = task.effector(env)
        dist = np.linalg.norm(task.target - pos, axis=1)
        toward = hit_speed_along(task.target, pos, vel, task.hit_root(env))
        root = np.linalg.norm(task.target[:, :2] - env.qpos[:, :2], axis=1)
        near_at[(near_at < 0) & active & (root < task.cfg.near_distance)] = t + 1
        hit_at[(hit_at < 0) & active & task.hit] = t + 1
        closest = np.where(active, np.minimum(closest, dist), closest)
        best_speed = np.where(active & (dist < 2 * task.cfg.hit_radius), np.maximum(best_speed, toward), best_speed)
        active &= ~(term | trunc)
    return {"start": start, "near_at": near_at, "hit_at": hit_at, "closest": closest, "best_speed": best_speed,
            "hit_radius": task.cfg.hit_radius, "hit_speed": task.cfg.hit_speed}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", help="a strike run folder")
    ap.add_argument("--episodes", type=int, default=32, help="episodes, all at once (at most 32, as amprl eval)")
    ap.add_argument("--seed", type=int, default=1234, help="the starts' seed (amprl eval's default)")
    a = ap.parse_args()
    p = probe(a.run, min(a.episodes, 32), a.seed)
    print("start (m)  near at  hit at  closest (m)  best speed towards (m/s)")
    for k in np.argsort(p["start"]):
        print(f"{p['start'][k]:9.1f}  {p['near_at'][k]:7d}  {p['hit_at'][k]:6d}  {p['closest'][k]:11.2f}  "
              f"{p['best_speed'][k]:8.2f}")
    near, hit = p["near_at"] > 0, p["hit_at"] > 0
    close, fast = p["closest"] < p["hit_radius"], p["best_speed"] >= p["hit_speed"]
    print(f"reached the near zone: {near.mean():.2f} (median step {np.median(p['near_at'][near]) if near.any() else '—'}); "
          f"hit: {hit.mean():.2f}; effector within the hit radius: {close.mean():.2f}; at the hit speed within "
          f"2× the radius: {fast.mean():.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
