"""The episode-length curriculum: a time limit that grows with the samples trained.

DeepMimic's AMP runs (``args/train_amp_humanoid3d_*_args.txt``: ``time_lim_*``, ``time_end_lim_*``,
``anneal_samples``) start with 0.5 s episodes and anneal to 20 s over 32M samples, so that early
training visits every phase of a clip many times (reference state init) instead of rewarding survival.
Here the limit goes from ``env.episode_steps_start`` to ``env.episode_steps`` over
``env.episode_anneal_samples`` trained samples, as ``(samples / anneal)^env.episode_anneal_power`` (1: linear;
the authors' cAnnealer is pow 4). Truncation at the limit bootstraps as every truncation.

Both drivers compute it from the policy version: the embedded trainer has trained
``updates × steps_per_iteration × num_envs`` samples after ``updates`` policy updates, and so has the
learner service (its batch is the same size), so an actor with policy version ``(_, updates)`` uses the
limit the embedded trainer would.
"""

from __future__ import annotations

from amprl.config import Config, EnvConfig


def trained_samples(cfg: Config, updates: int) -> int:
    """Samples the policy of version ``(_, updates)`` was trained on."""
    return updates * cfg.train.steps_per_iteration * cfg.env.num_envs


def time_limit(env_cfg: EnvConfig, samples: int) -> int:
    """The time limit (control steps) after ``samples`` trained samples."""
    start, end = env_cfg.episode_steps_start, env_cfg.episode_steps
    if start is None or samples >= env_cfg.episode_anneal_samples:
        return end
    blend = samples / env_cfg.episode_anneal_samples
    if env_cfg.episode_anneal_power != 1.0:  # (linear: the expression before the power existed, bit for bit)
        blend = blend**env_cfg.episode_anneal_power
    return int(round(start + (end - start) * blend))


def version_time_limit(cfg: Config, updates: int) -> int:
    """The time limit of rollouts by the policy of version ``(_, updates)``."""
    return time_limit(cfg.env, trained_samples(cfg, updates))


def apply_time_limit(env, cfg: Config, updates: int) -> int:
    """Set ``env``'s time limit for a rollout by the policy of version ``(_, updates)``; returns it."""
    env.time_limit = version_time_limit(cfg, updates)
    return env.time_limit
