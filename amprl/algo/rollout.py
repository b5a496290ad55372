"""The one loop that runs a policy in a CharacterEnv (training rollouts, evaluation, rendering)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
import torch

from amprl.env.env import CharacterEnv
from amprl.nn.models import GaussianPolicy

EPISODE_KEYS = ("length", "task_return", "normalized_task_return", "terminated")


@dataclass
class Step:
    """One control step of all envs: what went in, what came out."""

    obs: np.ndarray  # [N, obs_dim] the observation the action was chosen from
    action: np.ndarray  # [N, A]
    log_prob: np.ndarray | None  # [N] behaviour log-probability (None for a policy without one)
    reward: np.ndarray  # [N] task reward
    terminated: np.ndarray  # [N] bool
    truncated: np.ndarray  # [N] bool
    next_obs: np.ndarray  # [N, obs_dim] observation after the step, pre-reset (final_obs where an episode ended)
    obs_after: np.ndarray  # [N, obs_dim] what the env returned: the reset observation where an episode ended
    info: dict


Actor = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray | None]]


def policy_actor(policy: GaussianPolicy, generator: torch.Generator | None = None, deterministic: bool = False) -> Actor:
    def act(obs: np.ndarray):
        a, logp = policy.act(torch.from_numpy(obs), generator, deterministic)
        return a.numpy(), logp.numpy()

    return act


Terminator = Callable[[Step], np.ndarray]  # a step → env ids whose (still running) episodes end now


def run_policy(env: CharacterEnv, act: Actor, obs: np.ndarray, num_steps: int,
               terminate: Terminator | None = None) -> Iterator[Step]:
    """Step ``env`` ``num_steps`` times from ``obs`` with actions from ``act``; yields each :class:`Step`.
    ``terminate`` (e.g. :class:`amprl.algo.style_termination.StyleTermination`) may end more episodes
    after each step; they count as terminated, and the env resets them."""
    for _ in range(num_steps):
        a, logp = act(obs)
        nobs, r, term, trunc, info = env.step(a)
        pre_reset = nobs.copy()
        if "final_obs" in info:
            ended = term | trunc
            pre_reset[ended] = info["final_obs"][ended]
        step = Step(obs, a, logp, r, term, trunc, pre_reset, nobs, info)
        if terminate is not None:
            end_early(env, step, terminate(step))
        yield step
        obs = step.obs_after


def end_early(env: CharacterEnv, step: Step, ids: np.ndarray) -> None:
    """End the episodes of ``ids`` at ``step`` (terminated, no bootstrap) and reset those envs."""
    ids = np.asarray(ids, dtype=np.int64)
    if not len(ids):
        return
    step.terminated = step.terminated.copy()
    step.terminated[ids] = True
    new_obs, stats = env.end_episodes(ids)
    step.obs_after = step.obs_after.copy()
    step.obs_after[ids] = new_obs
    if "episodes" in step.info:
        old = step.info["episodes"]
        stats = {k: np.concatenate([np.asarray(old[k]), np.asarray(v)]) for k, v in stats.items()}
    step.info = {**step.info, "episodes": stats}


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

    def to(self, device) -> "Rollout":
        return Rollout(**{k: getattr(self, k).to(device) for k in ROLLOUT_TENSORS}, policy_version=self.policy_version,
                       episodes=self.episodes)


@torch.no_grad()
def collect_rollout(env: CharacterEnv, policy: GaussianPolicy, obs: np.ndarray, num_steps: int,
                    generator: torch.Generator, policy_version: tuple[int, int], deterministic: bool = False,
                    terminate: Terminator | None = None):
    """→ (Rollout, last observation to continue from). Actions are sampled with ``generator``;
    ``terminate``: see :func:`run_policy`."""
    buf = {k: [] for k in ("obs", "actions", "log_probs", "task_rewards", "amp_obs", "next_obs", "terminated", "truncated")}
    episodes = {k: [] for k in (*EPISODE_KEYS, "env_ids")}
    for s in run_policy(env, policy_actor(policy, generator, deterministic), obs, num_steps, terminate):
        if "episodes" in s.info:
            for k in episodes:
                episodes[k].append(np.asarray(s.info["episodes"][k]))
        buf["obs"].append(s.obs)
        buf["actions"].append(s.action)
        buf["log_probs"].append(s.log_prob)
        buf["task_rewards"].append(s.reward.astype(np.float32))
        buf["amp_obs"].append(s.info["amp_obs"])
        buf["next_obs"].append(s.next_obs)
        buf["terminated"].append(s.terminated)
        buf["truncated"].append(s.truncated)
        obs = s.obs_after
    stacked = {k: torch.from_numpy(np.stack(v)) for k, v in buf.items()}
    eps = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in episodes.items()}
    return Rollout(**stacked, policy_version=policy_version, episodes=eps), obs


ROLLOUT_TENSORS = ("obs", "actions", "log_probs", "task_rewards", "amp_obs", "next_obs", "terminated", "truncated")


def rollout_state(r: Rollout) -> dict:
    """A rollout as checkpoint data (tensors on the host and plain values)."""
    return {**{k: getattr(r, k).cpu() for k in ROLLOUT_TENSORS}, "policy_version": list(r.policy_version),
            "episodes": dict(r.episodes)}


def rollout_from_state(s: dict) -> Rollout:
    """The inverse of :func:`rollout_state` (its numpy arrays back to tensors, the episodes' stay numpy)."""
    return Rollout(**{k: torch.as_tensor(s[k]) for k in ROLLOUT_TENSORS}, policy_version=tuple(s["policy_version"]),
                   episodes={k: np.asarray(v) for k, v in s["episodes"].items()})


def rollout_metrics(rollout: Rollout, style_rewards: torch.Tensor, rewards: torch.Tensor) -> dict:
    """The per-iteration numbers of a scored rollout (the same row in the embedded and the cluster run)."""
    ep = rollout.episodes
    ended = len(ep.get("length", ()))
    mean = lambda k: float(np.mean(ep[k])) if ended else float("nan")  # noqa: E731
    return {
        "policy_version": list(rollout.policy_version),
        "style_reward": style_rewards.mean().item(), "task_reward": rollout.task_rewards.mean().item(),
        "total_reward": rewards.mean().item(), "episode_length": mean("length"), "episodes_ended": int(ended),
        "fall_rate": mean("terminated"), "normalized_task_return": mean("normalized_task_return"),
    }


@torch.no_grad()
def collect_device_rollout(loop, policy: GaussianPolicy, obs: torch.Tensor, num_steps: int,
                           generator: torch.Generator, policy_version: tuple[int, int], deterministic: bool = False):
    """:func:`collect_rollout` on :class:`amprl.env.device_loop.DeviceLoop`: the policy, the action noise
    (``generator`` on the loop's device) and every array stay on the device; the ended episodes'
    statistics come back once, at the end."""
    loop.prepare()
    keys = ("obs", "actions", "log_probs", "task_rewards", "amp_obs", "next_obs", "terminated", "truncated")
    buf = {k: [] for k in (*keys, "length", "task_return")}
    for _ in range(num_steps):
        a, logp = policy.act(obs, generator, deterministic)
        nobs, next_obs, r, term, trunc, amp, length, ret = loop.step(a)
        for k, v in zip(keys, (obs, a, logp, r, amp, next_obs, term, trunc)):
            buf[k].append(v)
        buf["length"].append(length)
        buf["task_return"].append(ret)
        obs = nobs
    loop.finish()
    stacked = {k: torch.stack(v) for k, v in buf.items()}
    ended = (stacked["terminated"] | stacked["truncated"]).cpu().numpy()
    host = {k: stacked.pop(k).cpu().numpy()[ended] for k in ("length", "task_return")}
    episodes = {**host, "normalized_task_return": host["task_return"] / loop.env.time_limit,
                "terminated": stacked["terminated"].cpu().numpy()[ended], "env_ids": np.nonzero(ended)[1]}
    return Rollout(**stacked, policy_version=policy_version, episodes=episodes), obs
