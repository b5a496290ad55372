"""The builder: one place that turns a ``Config`` into the pieces of an AMP agent.

The embedded trainer and every service build their motion library, env, networks and optimisers
here, so the serial and the distributed agent are the same agent. Nothing here needs ``MjData``
except :func:`build_env`: the learner and the discriminator get their dimensions from
:func:`model_dims` (the character model and the task), not from a simulator.
"""

from __future__ import annotations

import logging

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from amprl.character import Character, load_character
from amprl.checkpoint import load_checkpoint
from amprl.config import Config
from amprl.env.env import CharacterEnv
from amprl.env.observations import body_obs_dim
from amprl.features import amp_feature_dim
from amprl.motion.library import MotionLibrary
from amprl.motion.sources import load_specs
from amprl.nn.models import Discriminator, GaussianPolicy, ValueNet
from amprl.nn.normalizer import RunningNorm
from amprl.run_folder import CHECKPOINT, run_config_path
from amprl.tasks import make_task


@dataclass(frozen=True)
class ModelDims:
    obs_dim: int
    action_dim: int
    amp_obs_dim: int


def build_motion_library(cfg: Config, character: Character | None = None) -> MotionLibrary:
    character = character or load_character(cfg.character.name)
    motions = load_specs(cfg.motion.clips, character)
    return MotionLibrary(motions, cfg.motion.weights, character, world_root=cfg.env.world_root)


def build_env(cfg: Config, seed: int | None = None, num_envs: int | None = None,
              motion_lib: MotionLibrary | None = None) -> CharacterEnv:
    lib = motion_lib or build_motion_library(cfg)
    env_cfg = cfg.env if num_envs is None else cfg.env.model_copy(update={"num_envs": num_envs})
    cls = CharacterEnv
    if env_cfg.backend == "warp":
        from amprl.env.warp_env import WarpCharacterEnv as cls  # (the warp extra: imported only when asked for)
    return cls(env_cfg, cfg.task, lib, seed=cfg.train.seed if seed is None else seed, character=lib.character)


def model_dims(cfg: Config, character: Character) -> ModelDims:
    """Network input/output sizes from the character and the task alone (no simulator)."""
    goal_dim = make_task(cfg.task).goal_dim
    return ModelDims(obs_dim=body_obs_dim(character.model.nbody - 1) + goal_dim, action_dim=character.num_dof,
                     amp_obs_dim=cfg.env.num_amp_obs_steps * amp_feature_dim(character))


def mean_reference_action(lib: MotionLibrary) -> np.ndarray:
    """The normalised action whose PD targets are the mean joint angles over all reference frames."""
    c = lib.character
    dofs = np.concatenate([m.qpos[:, 7 : 7 + c.num_dof] for m in lib.motions])
    mean = np.clip(dofs.mean(axis=0), c.dof_low, c.dof_high)
    mid, half = 0.5 * (c.dof_low + c.dof_high), 0.5 * (c.dof_high - c.dof_low)
    return np.clip((mean - mid) / half, -0.95, 0.95)


def build_models(cfg: Config, dims: ModelDims, lib: MotionLibrary):
    """(policy, value, discriminator), initialised from torch's global RNG in that order."""
    obs_norm = RunningNorm(dims.obs_dim)
    policy = GaussianPolicy(dims.obs_dim, dims.action_dim, tuple(cfg.ppo.hidden), cfg.ppo.log_std, cfg.ppo.learn_std,
                            obs_norm, initial_action=mean_reference_action(lib))
    value = ValueNet(dims.obs_dim, tuple(cfg.ppo.hidden), obs_norm)
    disc = Discriminator(dims.amp_obs_dim, tuple(cfg.amp.hidden))
    return policy, value, disc


def build_policy_optimizers(cfg: Config, policy: GaussianPolicy, value: ValueNet):
    policy_opt = torch.optim.Adam([q for q in policy.parameters() if q.requires_grad], lr=cfg.ppo.policy_lr)
    value_opt = torch.optim.Adam(value.net.parameters(), lr=cfg.ppo.value_lr)
    return policy_opt, value_opt


def build_disc_optimizer(cfg: Config, disc: Discriminator):
    """SGD with momentum [paper; Adam was measured worse and retired: docs/changelog.md]."""
    return torch.optim.SGD(disc.net.parameters(), lr=cfg.amp.learning_rate, momentum=cfg.amp.momentum)


def set_learning_rates(cfg: Config, policy_opt=None, value_opt=None, disc_opt=None) -> None:
    """After an optimiser state is restored, the config's learning rates win."""
    for opt, lr in ((policy_opt, cfg.ppo.policy_lr), (value_opt, cfg.ppo.value_lr), (disc_opt, cfg.amp.learning_rate)):
        if opt is not None:
            for group in opt.param_groups:
                group["lr"] = lr


def restore_config_settings(cfg: Config, policy: GaussianPolicy, policy_opt=None, value_opt=None, disc_opt=None) -> None:
    """After a checkpoint restore, the config wins over the two settings state dicts carry: the
    optimisers' learning rates and the fixed action log-std (everything else is read from the config)."""
    set_learning_rates(cfg, policy_opt, value_opt, disc_opt)
    if not cfg.ppo.learn_std:
        with torch.no_grad():
            policy.log_std.fill_(cfg.ppo.log_std)


def task_reward_weight(cfg: Config) -> float:
    """w_G: the config's, or the task's own default (0 for style, 0.5 for the goal tasks)."""
    w = cfg.amp.task_reward_weight
    return make_task(cfg.task).task_reward_weight if w is None else w


@dataclass
class TrainedRun:
    cfg: Config
    env: CharacterEnv
    policy: GaussianPolicy
    value: ValueNet
    disc: Discriminator
    state: dict


def load_run_config(run_dir: str | Path) -> tuple[Config, dict]:
    run_dir = Path(run_dir)
    cfg = Config.load_run(run_config_path(run_dir))
    if cfg.retired:
        logging.getLogger("amprl").warning(
            "%s trained with %s, an option this amprl no longer has (docs/changelog.md): its env is built as amprl "
            "builds it now", run_dir, ", ".join(f"{k}={v!r}" for k, v in cfg.retired.items()))
    return cfg, load_checkpoint(run_dir / CHECKPOINT)


def load_trained_run(run_dir: str | Path, num_envs: int = 1, seed: int | None = None,
                     episode_steps: int | None = None,
                     backend: str = "mujoco") -> TrainedRun:
    """Load a run folder → build its env and networks → load the trained weights (eval, render, export).

    ``backend``:
    the simulator the trained policy is run on, C MuJoCo by default whatever the run trained with (the two
    agree, tests/unit/test_warp_backend.py), so a run trained on a GPU evaluates and renders anywhere."""
    cfg, state = load_run_config(run_dir)
    cfg.env = cfg.env.model_copy(update={"backend": backend})
    if episode_steps is not None:
        cfg.env.episode_steps = episode_steps
    env = build_env(cfg, seed=seed, num_envs=num_envs)
    policy, value, disc = build_models(cfg, model_dims(cfg, env.character), env.motion_lib)
    policy.load_state_dict(state["policy"])
    value.load_state_dict(state["value"])
    disc.load_state_dict(state["disc"])
    return TrainedRun(cfg, env, policy, value, disc, state)
