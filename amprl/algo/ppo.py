"""PPO update: clipped surrogate, value loss, action-bound loss, minibatch epochs, Adam.

Lagged data (the distributed service, ``cluster.max_policy_lag`` ≥ 1) uses the *decoupled* PPO
objective [Hilton, Cobbe, Schulman 2021, "Batch size-invariance for policy optimization"]: the
ratio is clipped around the **proximal** policy — the learner's policy at the start of this round —
not around the behaviour policy that collected the data, and each sample's surrogate is weighted
by π_prox/π_behaviour (truncated at ``ppo.off_policy_weight_clip``, as V-trace's ρ̄). With data
one update old the behaviour policy is two rounds behind the updated one; with the fixed small
action σ its ratio left the clip range for ~3/4 of the samples and learning slowed (docs/experiments/cluster.md).
On-policy data (lag 0, the embedded trainer) is the standard objective, bit for bit.
"""

from __future__ import annotations

import torch

from amprl.algo.gae import compute_gae
from amprl.nn.models import GaussianPolicy, ValueNet, gaussian_log_prob


def clipped_surrogate_loss(ratio: torch.Tensor, adv: torch.Tensor, clip: float) -> torch.Tensor:
    """−E[min(ρA, clip(ρ, 1−ε, 1+ε)A)]."""
    return -torch.min(ratio * adv, torch.clamp(ratio, 1 - clip, 1 + clip) * adv).mean()


def action_bound_loss(mu: torch.Tensor) -> torch.Tensor:
    """Σ over DoFs of the squared excess of the action mean outside [-1, 1], batch mean."""
    return (torch.relu(mu - 1.0) ** 2 + torch.relu(-1.0 - mu) ** 2).sum(-1).mean()


@torch.no_grad()
def add_proximal_log_probs(policy: GaussianPolicy, batch: dict, lag: torch.Tensor, anchor_fresh: bool = False) -> dict:
    """For lagged samples (``lag`` ``[B]`` > 0), the current policy's log-probs of their actions as
    ``prox_log_probs`` (the decoupled objective's anchor); fresh samples keep their behaviour ones.

    ``anchor_fresh`` (a bf16 policy): the fresh samples' anchors too are recomputed here, by the forward pass
    the update will use, and their behaviour log-probs set to the same numbers (weight exactly 1). The anchor
    is mathematically the same policy; recomputed, the ratio's first value is exactly 1 instead of carrying the
    difference between two roundings of μ (~0.03 nats at σ = 0.055; 0.15 at worst, near the clip's 0.18)."""
    lagged = lag > 0
    if not anchor_fresh and not bool(lagged.any()):
        return batch
    prox = policy.log_prob(batch["obs"], batch["actions"])
    if anchor_fresh:
        return {**batch, "log_probs": torch.where(lagged, batch["log_probs"], prox), "prox_log_probs": prox}
    return {**batch, "prox_log_probs": torch.where(lagged, prox, batch["log_probs"])}


def ppo_update(policy: GaussianPolicy, value: ValueNet, policy_opt, value_opt, batch: dict, cfg,
               generator: torch.Generator) -> dict:
    """``batch``: flat tensors obs, actions, log_probs, advantages, returns (``[B, ...]``), and for
    lagged data ``prox_log_probs`` (:func:`add_proximal_log_probs`)."""
    B = batch["obs"].shape[0]
    adv = batch["advantages"]
    if cfg.normalize_advantages:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    prox = batch.get("prox_log_probs")
    anchor = batch["log_probs"] if prox is None else prox
    if prox is not None:  # π_prox / π_behaviour, truncated
        adv = adv * torch.exp(prox - batch["log_probs"]).clamp(max=cfg.off_policy_weight_clip)
    sums = {"policy_loss": 0.0, "value_loss": 0.0, "bound_loss": 0.0, "clip_fraction": 0.0, "approx_kl": 0.0}
    n = 0
    for _ in range(cfg.epochs):
        perm = torch.randperm(B, generator=generator)
        for start in range(0, B, cfg.minibatch_size):
            idx = perm[start : start + cfg.minibatch_size]
            obs, act = batch["obs"][idx], batch["actions"][idx]
            mu = policy.mean(obs)
            logp = gaussian_log_prob(mu, policy.log_std, act)
            ratio = torch.exp(logp - anchor[idx])
            policy_loss = clipped_surrogate_loss(ratio, adv[idx], cfg.clip)
            bound_loss = action_bound_loss(mu)
            v = value(obs)
            value_loss = 0.5 * ((v - batch["returns"][idx]) ** 2).mean()
            policy_opt.zero_grad(set_to_none=True)
            (policy_loss + cfg.bound_loss_weight * bound_loss).backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), cfg.max_grad_norm)
            policy_opt.step()
            value_opt.zero_grad(set_to_none=True)
            (cfg.value_loss_weight * value_loss).backward()
            torch.nn.utils.clip_grad_norm_(value.parameters(), cfg.max_grad_norm)
            value_opt.step()
            with torch.no_grad():
                sums["policy_loss"] += policy_loss.item()
                sums["value_loss"] += value_loss.item()
                sums["bound_loss"] += bound_loss.item()
                sums["clip_fraction"] += ((ratio - 1).abs() > cfg.clip).float().mean().item()
                sums["approx_kl"] += ((ratio - 1) - torch.log(ratio)).mean().item()
            n += 1
    return {k: v / max(n, 1) for k, v in sums.items()}


def ppo_batch(value: ValueNet, rollout, rewards: torch.Tensor, cfg) -> tuple[dict, torch.Tensor]:
    """Flat PPO batch (obs, actions, log_probs, GAE advantages, TD(λ) returns) of a ``[T, N]`` rollout,
    and V(s_t) ``[T, N]``. Truncated steps bootstrap from V(next_obs) (the pre-reset observation)."""
    T, N = rewards.shape
    flat = lambda x: x.reshape(T * N, *x.shape[2:])  # noqa: E731
    with torch.no_grad():
        values = value(flat(rollout.obs)).reshape(T, N)
        next_values = value(flat(rollout.next_obs)).reshape(T, N)
    adv, ret = compute_gae(rewards, values, next_values, rollout.terminated, rollout.truncated, cfg.gamma, cfg.lam)
    batch = {"obs": flat(rollout.obs), "actions": flat(rollout.actions), "log_probs": flat(rollout.log_probs),
             "advantages": flat(adv), "returns": flat(ret)}
    return batch, values


def policy_round(policy: GaussianPolicy, value: ValueNet, policy_opt, value_opt, batch: dict, cfg,
                 generator: torch.Generator) -> dict:
    """PPO on one batch, then the observation normaliser takes the batch's observations (after the
    update, so the behaviour log-probs of the batch stayed those of the policy that collected it)."""
    m = ppo_update(policy, value, policy_opt, value_opt, batch, cfg, generator)
    policy.obs_norm.update(batch["obs"])  # for the next rollout (log-probs stay on-policy)
    return m
