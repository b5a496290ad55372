"""The task plugin interface. A task adds its objects to the scene, samples goals, observes them in
the character's heading frame, and scores the step. All per-step methods are vectorised over envs.

Normalised task return (paper Table 1: "0 is the minimum possible return per episode, 1 the
maximum"): every task reward is in [0, 1] per step, so an episode's normalised return is
``Σ_t r_G,t / episode_steps`` — the time limit, not the actual length, so falling early costs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

from amprl import rotations as rot
from amprl.config import TaskConfig


class TaskEnv(Protocol):
    """What a task reads of the env it is bound to (:class:`amprl.env.env.CharacterEnv` is one): the tasks
    depend on this, not on the env module, so that the env may import the tasks and not the other way round."""

    num_envs: int
    dt: float
    rng: np.random.Generator
    model: mujoco.MjModel
    datas: list
    character: object
    motion_lib: object
    cfg: object
    qpos: np.ndarray  # [N, nq]
    qvel: np.ndarray  # [N, nv]
    xpos: np.ndarray  # [N, B, 3] character bodies
    xquat: np.ndarray  # [N, B, 4]
    episode_step: np.ndarray  # [N]
    reset_motion_id: np.ndarray  # [N]
    reset_time: np.ndarray  # [N]
    time_limit: int

    @property
    def com_vel(self) -> np.ndarray: ...


class Task:
    name = "base"
    goal_dim = 0
    task_reward_weight = 0.5  # w_G [paper Table 4]; the env reports r_G, the learner mixes

    def __init__(self, cfg: TaskConfig):
        self.cfg = cfg

    # --- scene ---------------------------------------------------------------------------------
    def build(self, spec: mujoco.MjSpec) -> None:
        """Add this task's bodies to the scene (after the character, so its indices stay put)."""

    def bind(self, env: "TaskEnv") -> None:
        """Look up ids in the compiled model and allocate per-env goal arrays."""

    def ground_geoms(self, model: mujoco.MjModel) -> list[int]:
        """Geoms that count as ground for early termination (the floor; terrain adds its own)."""
        return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")]

    # --- episode -------------------------------------------------------------------------------
    def reset(self, env: "TaskEnv", env_ids: np.ndarray) -> None:
        """Sample goals (and place objects in ``env.datas[i]``) for the envs being reset."""

    def post_step(self, env: "TaskEnv") -> None:
        """After physics and state read-out: goal timers, hit detection, …"""

    def terminated(self, env: "TaskEnv") -> np.ndarray | None:
        """Per env: does the task end the episode as a failure now (beside falls)? None: never."""
        return None

    def truncated(self, env: "TaskEnv") -> np.ndarray | None:
        """Per env: does the task end the episode without failure now (beside the time limit)? None: never."""
        return None

    def goal_obs(self, env: "TaskEnv") -> np.ndarray:
        return np.zeros((env.num_envs, 0), dtype=np.float32)

    def reward(self, env: "TaskEnv") -> np.ndarray:
        return np.zeros(env.num_envs)

    def focus(self, env: "TaskEnv", i: int) -> np.ndarray | None:
        """A world point ``amprl render`` keeps in view beside the character (the goal), or None."""
        return None

    def markers(self, env: "TaskEnv", i: int) -> list["Marker"]:
        """What ``amprl render`` draws for env ``i``'s goal that the scene does not show by itself."""
        return []


@dataclass(frozen=True)
class Marker:
    """A decoration geom for the renderer (``mjv_initGeom``): not part of the simulated scene."""

    type: int  # mujoco.mjtGeom
    size: tuple[float, float, float]
    pos: np.ndarray  # [3]
    mat: np.ndarray  # [3, 3] rotation: the geom's local axes as columns
    rgba: tuple[float, float, float, float]


def arrow_marker(start: np.ndarray, direction_xy: np.ndarray, length: float, rgba) -> Marker:
    """A horizontal arrow from ``start`` along ``direction_xy`` (a MuJoCo arrow points along its local z)."""
    z = np.array([direction_xy[0], direction_xy[1], 0.0]) / max(np.linalg.norm(direction_xy), 1e-9)
    x = np.array([0.0, 0.0, 1.0])
    return Marker(int(mujoco.mjtGeom.mjGEOM_ARROW), (0.06, 0.06, length), np.asarray(start, float),
                  np.stack([x, np.cross(z, x), z], axis=1), rgba)


def heading_frame(env: "TaskEnv") -> tuple[np.ndarray, np.ndarray]:
    """(inverse heading quaternion [N, 4], root position [N, 3]) of the current state."""
    q = env.qpos[:, 3:7]
    return rot.about_z(-rot.heading_angle(q)), env.qpos[:, 0:3]


def to_local_xy(env: "TaskEnv", world_xy: np.ndarray) -> np.ndarray:
    """World points ``[N, 2]`` (on the ground plane) → heading-frame xy relative to the root."""
    inv_h, root = heading_frame(env)
    rel = np.concatenate([world_xy - root[:, :2], np.zeros((len(root), 1))], axis=1)
    return rot.rotate(inv_h, rel)[:, :2]


def resample_timer(rng: np.random.Generator, lo: int, hi: int, n: int) -> np.ndarray:
    return rng.integers(lo, hi + 1, size=n)


class ResampledGoalTask(Task):
    """A task whose goal is drawn at reset and again after a random number of control steps
    (``resample_steps_min``–``resample_steps_max``). Subclasses implement ``sample_goal``."""

    def bind(self, env):
        self.timer = np.zeros(env.num_envs, dtype=np.int64)

    def sample_goal(self, env, ids) -> None:
        raise NotImplementedError

    def _sample(self, env, ids):
        self.sample_goal(env, ids)
        self.timer[ids] = resample_timer(env.rng, self.cfg.resample_steps_min, self.cfg.resample_steps_max, len(ids))

    def reset(self, env, ids):
        self._sample(env, ids)

    def post_step(self, env):
        self.timer -= 1
        due = np.flatnonzero(self.timer <= 0)
        if len(due):
            self._sample(env, due)
