"""What an ideal mover could score: the normalised task return of a kinematic point that goes straight to
each goal at a fixed speed, for heading, location and strike, under each time limit and target rule.

    python bench/task_ceiling.py [--speeds 1.0 1.5 3.0] [--limits 300 600] [--episodes 4096] [--out JSON]

No physics and no policy: the root moves along the goal at ``speed`` m/s from the first control step
(turning is free), its CoM velocity is that motion, and the rewards are the tasks' own functions
(:mod:`amprl.tasks`) on the tasks' own goal samplers, so the numbers move with any change to them.

* heading: CoM velocity ``min(v*, speed)`` along d* (the goal's v* ~ U[1, 5] m/s: a walker cannot reach
  the fast ones); d* and v* redrawn every 150–300 steps change nothing here, turning being free;
* location: straight to x* and standing on it until the goal is redrawn (every 150–300 steps);
* strike (``--strike-rules paper code``): straight to the target until the root is within ``--reach``
  (0.6 m) of it horizontally, the hand moving with the body; then a punch of ``--punch-steps`` control
  steps (0.3 s) paid r_near's maximum, then the hit: 1 for the rest of the episode.

It is an upper bound on what walking at that speed earns (a real character must turn, accelerate
and stay up), used to read a measured return against the time limit it was measured under: the paper's
Table 1 episodes are 20 s (600 steps: the authors' code ends task episodes there, and Table 3 says so),
``amprl``'s default is 10 s (300).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from amprl.config import TaskConfig
from amprl.tasks.heading import heading_reward
from amprl.tasks.location import location_reward, sample_in_disc
from amprl.tasks.strike import sample_targets, strike_reward

DT = 1.0 / 30.0  # control step, s (env.control_hz)


def _step_towards(root, target, speed):
    """Move ``root`` [N, 2] ``speed · DT`` towards ``target``, stopping on it; returns (root, velocity [N, 3])."""
    delta = target - root
    dist = np.linalg.norm(delta, axis=1, keepdims=True)
    move = np.minimum(dist, speed * DT)
    step = delta / np.maximum(dist, 1e-9) * move
    return root + step, np.concatenate([step / DT, np.zeros((len(root), 1))], axis=1)


def _resample_at(rng, cfg: TaskConfig, n):
    return rng.integers(cfg.resample_steps_min, cfg.resample_steps_max + 1, n)


def heading_ceiling(rng, n, limit, speed, cfg: TaskConfig) -> float:
    v_star = rng.uniform(cfg.speed_min, cfg.speed_max, n)
    direction = np.stack([np.ones(n), np.zeros(n)], axis=1)
    com = np.concatenate([direction * np.minimum(v_star, speed)[:, None], np.zeros((n, 1))], axis=1)
    return float(np.mean(heading_reward(direction, v_star, com, zero_unless_advancing=True)))


def location_ceiling(rng, n, limit, speed, cfg: TaskConfig) -> float:
    root = np.zeros((n, 2))
    target, timer = sample_in_disc(rng, root, cfg.target_distance_max), _resample_at(rng, cfg, n)
    total = np.zeros(n)
    for _ in range(limit):
        root, vel = _step_towards(root, target, speed)
        total += location_reward(target, root, vel, cfg.location_speed)
        timer -= 1
        due = timer <= 0
        if due.any():
            target[due] = sample_in_disc(rng, root[due], cfg.target_distance_max)
            timer[due] = _resample_at(rng, cfg, int(due.sum()))
    return float(np.mean(total / limit))


def strike_ceiling(rng, n, limit, speed, cfg: TaskConfig, reach=0.6, punch_steps=9) -> float:
    root = np.zeros((n, 2))
    target = sample_targets(rng, root, np.zeros(n), cfg.strike_rule, cfg.target_distance_max)
    punching, hit = np.zeros(n, dtype=int), np.zeros(n, dtype=bool)
    total = np.zeros(n)
    for _ in range(limit):
        walking = ~hit & (punching == 0) & (np.linalg.norm(target[:, :2] - root, axis=1) > reach)
        new_root, vel = _step_towards(root, target[:, :2], speed)
        root = np.where(walking[:, None], new_root, root)
        vel[~walking] = 0.0
        eff = np.concatenate([root, target[:, 2:3]], axis=1)  # the hand at the target height, carried with the body
        r = strike_reward(hit, root, vel, target, eff, vel, cfg.near_distance, rule=cfg.strike_rule,
                          hit_speed=cfg.hit_speed)
        in_punch = ~hit & ~walking
        r[in_punch] = 0.6  # r_near at its maximum while the punch is thrown: 0.3 · 1 + 0.3
        total += r
        punching[in_punch] += 1
        hit |= punching >= punch_steps
    return float(np.mean(total / limit))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speeds", type=float, nargs="+", default=[1.0, 1.5, 3.0], help="the mover's speed, m/s")
    ap.add_argument("--limits", type=int, nargs="+", default=[300, 600], help="time limits, control steps")
    ap.add_argument("--strike-rules", nargs="+", default=["paper", "code"], choices=["paper", "code"],
                    help="task.strike_rule values to compare")
    ap.add_argument("--episodes", type=int, default=4096, help="episodes per cell, vectorised")
    ap.add_argument("--seed", type=int, default=0, help="goal sampling seed")
    ap.add_argument("--out", type=Path, help="also write the rows as JSON here")
    a = ap.parse_args()
    cases = [("heading", "paper", heading_ceiling), ("location", "paper", location_ceiling),
             *[("strike", rule, strike_ceiling) for rule in a.strike_rules]]
    rows = []
    for task, rule, fn in cases:
        cfg = TaskConfig(name=task, strike_rule=rule)
        for limit in a.limits:
            for speed in a.speeds:
                value = fn(np.random.default_rng(a.seed), a.episodes, limit, speed, cfg)
                rows.append({"task": task, "rule": rule, "limit_steps": limit, "speed": speed, "ceiling": value})
    print("| task | rule | time limit | mover's speed | ceiling (normalised return) |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['task']} | {r['rule']} | {r['limit_steps'] * DT:.0f} s | {r['speed']:.1f} m/s | {r['ceiling']:.3f} |")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps({"command": "python bench/task_ceiling.py", "args": vars(a) | {"out": str(a.out)},
                                     "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
