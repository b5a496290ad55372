"""Gymnasium API: ``gymnasium.make("amprl/Humanoid-v0", task=..., motion=...)`` and a vector env.

The reward Gymnasium sees is the *task* reward r_G (0 for ``style``). AMP's style reward needs a
discriminator, so every step's ``info["amp_obs"]`` carries the discriminator input
``[Φ(s), Φ(s')]`` (``num_amp_obs_steps × 105`` float32) for your own RL code, and
``info["task_reward_weight"]`` the paper's w_G for the task.

* ``AmprlHumanoidEnv``: one character; the caller resets after ``terminated or truncated``.
* ``AmprlVectorEnv``: N characters in one process (``gymnasium.vector.VectorEnv``) with
  same-step autoreset: an ended sub-env is reset inside ``step`` and its last observation is in
  ``info["final_obs"]`` (mask ``info["_final_obs"]``).
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from amprl.config import EnvConfig, TaskConfig, resolved_world_root
from amprl.env.env import CharacterEnv
from amprl.motion.library import MotionLibrary
from amprl.motion.sources import DEFAULT_MOTION, load_specs


def _make(num_envs, task, motion, seed, env_overrides, auto_reset) -> CharacterEnv:
    specs = [motion] if isinstance(motion, str) else list(motion)
    cfg = EnvConfig(num_envs=num_envs, **(env_overrides or {}))
    tcfg = task if isinstance(task, TaskConfig) else TaskConfig(name=task)
    lib = MotionLibrary(load_specs(specs), world_root=resolved_world_root(cfg.world_root, tcfg.name))
    return CharacterEnv(cfg, tcfg, lib, seed=seed, auto_reset=auto_reset)


def _spaces(env: CharacterEnv):
    obs = spaces.Box(-np.inf, np.inf, shape=(env.obs_dim,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(env.action_dim,), dtype=np.float32)
    return obs, act


class _Renderer:
    def __init__(self, env: CharacterEnv, width=480, height=360):
        from amprl.render import Camera, make_renderer

        self.renderer = make_renderer(env.model, width, height)
        self.camera = Camera()

    def frame(self, data):
        self.renderer.update_scene(data, camera=self.camera.follow(data.qpos[:3]))
        return self.renderer.render()

    def close(self):
        self.renderer.close()


class AmprlHumanoidEnv(gymnasium.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, task: str | TaskConfig = "style", motion=DEFAULT_MOTION, seed: int = 0,
                 env_overrides: dict | None = None, render_mode: str | None = None):
        self.env = _make(1, task, motion, seed, env_overrides, auto_reset=False)
        self.observation_space, self.action_space = _spaces(self.env)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(round(self.env.cfg.control_hz))}
        self._renderer = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self.env.reset(seed=seed)
        return obs[0], {"amp_obs": info["amp_obs"][0]}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(np.asarray(action, dtype=np.float64)[None])
        out = {"amp_obs": info["amp_obs"][0], "task_reward_weight": self.env.task.task_reward_weight}
        if "episodes" in info:
            out["episode"] = {k: v[0] for k, v in info["episodes"].items() if k != "env_ids"}
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), out

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = _Renderer(self.env)
        return self._renderer.frame(self.env.datas[0])

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class AmprlVectorEnv(VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 64, task: str | TaskConfig = "style", motion=DEFAULT_MOTION, seed: int = 0,
                 env_overrides: dict | None = None):
        self.env = _make(num_envs, task, motion, seed, env_overrides, auto_reset=True)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self.env)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed)
        return obs, info

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        done = terminated | truncated
        if done.any():
            info["_final_obs"] = done
        return obs, reward, terminated, truncated, info
