"""Environment throughput against a bare MuJoCo loop doing the same physics (issue: env benchmark).

    python bench/env_throughput.py --json

Both run in this process on one core (pinned with sched_setaffinity), 64 envs, random actions,
the style task, the same model and the same ``sim_substeps``:

* ``env_steps_per_s``: ``CharacterEnv.step`` control steps per second (× num_envs), including
  observations, Φ, rewards, termination and the resets it does;
* ``raw_mujoco_steps_per_s``: a loop over the same MjData count that only sets ``ctrl``, calls
  ``mj_step`` ``sim_substeps`` times and copies ``qpos``/``qvel``. So that it simulates the same
  kind of states (a random policy falls within ~20 steps; bodies lying on the floor make more
  contacts), the bare loop restarts every ``restart_every`` steps from reference-state-initialised
  poses, untimed.

``ratio`` = env / raw. Other tasks' env rates are reported too.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import mujoco
import numpy as np

from amprl.config import EnvConfig, TaskConfig
from amprl.env.env import CharacterEnv
from amprl.motion.library import MotionLibrary
from amprl.motion.sources import load_specs
from amprl.tasks import TASK_NAMES


def env_rate(task: str, num_envs: int, steps: int, lib, seed=0) -> tuple[float, CharacterEnv, float]:
    env = CharacterEnv(EnvConfig(num_envs=num_envs), TaskConfig(name=task), lib, seed=seed)
    env.reset()
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, num_envs, env.action_dim))
    episodes = 0
    t0 = time.perf_counter()
    for k in range(steps):
        *_, info = env.step(actions[k])
        if "episodes" in info:
            episodes += len(info["episodes"]["env_ids"])
    dt = time.perf_counter() - t0
    return steps * num_envs / dt, env, steps * num_envs / max(episodes, 1)


def raw_rate(env: CharacterEnv, steps: int, restart_every: int, seed=0) -> float:
    m = env.model
    datas = [mujoco.MjData(m) for _ in range(env.num_envs)]
    rng = np.random.default_rng(seed)
    ctrl = rng.uniform(-1, 1, (steps, env.num_envs, env.action_dim)) * env.action_half + env.action_mid
    ctrl = ctrl[:, :, env._ctrl_order]
    qpos = np.zeros((env.num_envs, m.nq))
    qvel = np.zeros((env.num_envs, m.nv))
    sub = env.cfg.sim_substeps
    timed = 0.0
    for k in range(steps):
        if k % restart_every == 0:  # untimed: restart from RSI poses like the env's resets
            env.reset(seed=seed + k)
            for i, d in enumerate(datas):
                d.qpos[:] = env.datas[i].qpos
                d.qvel[:] = env.datas[i].qvel
                mujoco.mj_forward(m, d)
        t0 = time.perf_counter()
        for i, d in enumerate(datas):
            d.ctrl[:] = ctrl[k, i]
            for _ in range(sub):
                mujoco.mj_step(m, d)
            qpos[i] = d.qpos
            qvel[i] = d.qvel
        timed += time.perf_counter() - t0
    return steps * env.num_envs / timed


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--num-envs", type=int, default=64, help="envs stepped together")
    p.add_argument("--steps", type=int, default=300, help="control steps per measurement")
    p.add_argument("--repeats", type=int, default=3, help="alternating env/raw measurements; the best of each is kept")
    p.add_argument("--all-tasks", action="store_true", help="also measure every other task's env rate")
    a = p.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    lib = MotionLibrary(load_specs(["builtin:walk"]))
    env_best, raw_best, ep_len = 0.0, 0.0, 0.0
    for r in range(a.repeats):
        rate, env, ep_len = env_rate("style", a.num_envs, a.steps, lib, seed=r)
        env_best = max(env_best, rate)
        raw_best = max(raw_best, raw_rate(env, a.steps, restart_every=max(1, int(round(ep_len))), seed=r))
    out = {
        "env_steps_per_s": round(env_best, 1),
        "raw_mujoco_steps_per_s": round(raw_best, 1),
        "ratio": round(env_best / raw_best, 4),
        "num_envs": a.num_envs,
        "sim_substeps": env.cfg.sim_substeps,
        "mean_episode_length_steps": round(ep_len, 1),
    }
    if a.all_tasks:
        out["task_env_steps_per_s"] = {t: round(env_rate(t, a.num_envs, a.steps, lib)[0], 1) for t in TASK_NAMES}
    print(json.dumps(out) if a.json else json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
