"""Rollout collection: run a policy in a CharacterEnv for ``num_steps`` and record what the learner needs."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from amprl.env.env import CharacterEnv
from amprl.nn.models import GaussianPolicy


@dataclass
class Rollout:
    """Arrays ``[T, N, ...]`` (T steps of N envs); torch float32 unless noted."""

    obs: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    task_rewards: torch.Tensor
    amp_obs: torch.Tensor  # [T, N, num_amp_obs_steps·Φ]: the transition of each step
    next_obs: torch.Tensor  # observation after each step, pre-reset (final_obs where an episode ended)
    terminated: torch.Tensor  # bool
    truncated: torch.Tensor  # bool
    policy_version: tuple[int, int]
    episodes: dict = field(default_factory=dict)  # lengths, task returns, terminated flags of ended episodes

    @property
    def num_samples(self) -> int:
        return self.obs.shape[0] * self.obs.shape[1]


@torch.no_grad()
def collect_rollout(env: CharacterEnv, policy: GaussianPolicy, obs: np.ndarray, num_steps: int,
                    generator: torch.Generator, policy_version: tuple[int, int], deterministic: bool = False):
    """→ (Rollout, last observation to continue from). Actions are sampled with ``generator``."""
    buf = {k: [] for k in ("obs", "actions", "log_probs", "task_rewards", "amp_obs", "next_obs", "terminated", "truncated")}
    episodes = {"length": [], "task_return": [], "normalized_task_return": [], "terminated": []}
    for _ in range(num_steps):
        o = torch.from_numpy(obs)
        dist = policy.dist(o)
        if deterministic:
            a = dist.mean
        else:
            a = dist.mean + dist.stddev * torch.randn(dist.mean.shape, generator=generator)
        logp = dist.log_prob(a).sum(-1)
        nobs, r, term, trunc, info = env.step(a.numpy())
        pre_reset = nobs.copy()
        if "final_obs" in info:
            ended = term | trunc
            pre_reset[ended] = info["final_obs"][ended]
            for k in episodes:
                episodes[k].append(np.asarray(info["episodes"][k]))
        buf["obs"].append(o)
        buf["actions"].append(a)
        buf["log_probs"].append(logp)
        buf["task_rewards"].append(torch.from_numpy(r.astype(np.float32)))
        buf["amp_obs"].append(torch.from_numpy(info["amp_obs"]))
        buf["next_obs"].append(torch.from_numpy(pre_reset))
        buf["terminated"].append(torch.from_numpy(term))
        buf["truncated"].append(torch.from_numpy(trunc))
        obs = nobs
    stacked = {k: torch.stack(v) for k, v in buf.items()}
    eps = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in episodes.items()}
    return Rollout(**stacked, policy_version=policy_version, episodes=eps), obs
