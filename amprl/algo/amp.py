"""The AMP discriminator (paper Eqs. 6–8): loss, style reward, replay of policy features, update.

Loss (LSGAN, the paper's objective), on normalised features z = norm(φ):

    E_M[(D(z) − 1)²] + E_π[(D(z) + 1)²] + (w_gp / 2) · E_M[‖∇_z D(z)‖²]
    + w_logit · ‖W_last‖² + w_decay · Σ‖W‖²   (logit regularisation and weight decay, [code])

The gradient penalty is taken with respect to the *normalised* reference input z — the input the
network actually sees. The BCE variant (``loss: bce``) replaces the first two terms by
``−log σ(D)`` on reference and ``−log(1 − σ(D))`` on policy samples.

Style reward: ``r_S = max(0, 1 − 0.25 (D − 1)²) · scale`` (LSGAN) or ``−log(1 − σ(D))`` clipped (BCE).
"""

from __future__ import annotations

import logging
import numpy as np
import torch
import torch.nn.functional as F

from amprl.nn.models import Discriminator

log = logging.getLogger("amprl")


def lsgan_terms(d_ref: torch.Tensor, d_pol: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return ((d_ref - 1) ** 2).mean(), ((d_pol + 1) ** 2).mean()


def bce_terms(d_ref: torch.Tensor, d_pol: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return F.binary_cross_entropy_with_logits(d_ref, torch.ones_like(d_ref)), F.binary_cross_entropy_with_logits(
        d_pol, torch.zeros_like(d_pol))


def disc_loss(disc: Discriminator, ref_amp_obs: torch.Tensor, pol_amp_obs: torch.Tensor, cfg) -> tuple[torch.Tensor, dict]:
    """Total loss and its parts. The normaliser must already include these batches (update first)."""
    z_ref = disc.amp_norm(ref_amp_obs).detach().requires_grad_(True)
    z_pol = disc.amp_norm(pol_amp_obs).detach()
    d_ref = disc.forward_normalized(z_ref)
    d_pol = disc.forward_normalized(z_pol)
    ref_term, pol_term = (lsgan_terms if cfg.loss == "lsgan" else bce_terms)(d_ref, d_pol)
    grad = torch.autograd.grad(d_ref.sum(), z_ref, create_graph=True)[0]
    gp = (grad**2).sum(-1).mean()
    logit = (disc.logit_layer.weight**2).sum()
    decay = sum((m.weight**2).sum() for m in disc.net if isinstance(m, torch.nn.Linear))
    loss = ref_term + pol_term + 0.5 * cfg.grad_penalty * gp + cfg.logit_reg * logit + cfg.weight_decay * decay
    threshold = 0.0
    metrics = {
        "disc_loss": loss.item(),
        "disc_grad_penalty": gp.item(),
        "disc_ref_mean": d_ref.mean().item(),
        "disc_policy_mean": d_pol.mean().item(),
        "disc_ref_accuracy": (d_ref > threshold).float().mean().item(),
        "disc_policy_accuracy": (d_pol < threshold).float().mean().item(),
    }
    return loss, metrics


@torch.no_grad()
def style_reward(disc: Discriminator, amp_obs: torch.Tensor, cfg) -> torch.Tensor:
    return style_reward_of_output(disc(amp_obs), cfg)


def style_reward_of_output(d: torch.Tensor, cfg) -> torch.Tensor:
    """The style reward of D's raw outputs ``d``."""
    if cfg.loss == "lsgan":
        r = torch.clamp(1 - 0.25 * (d - 1) ** 2, min=0.0)
    else:
        prob = torch.sigmoid(d)
        r = -torch.log(torch.clamp(1 - prob, min=1e-4))
    return r * cfg.style_reward_scale


@torch.no_grad()
def score_transitions(disc: Discriminator, amp_obs: torch.Tensor, task_rewards: torch.Tensor, task_weight: float,
                      cfg) -> tuple[torch.Tensor, torch.Tensor, float]:
    """(style reward, reward PPO sees), both shaped like ``task_rewards``, and the fraction of these
    transitions D classifies as policy (D < 0). ``amp_obs`` ``[..., amp_obs_dim]``.

    The scoring D has not trained on this batch yet, so that fraction is its accuracy on unseen
    policy samples — unlike ``disc_policy_accuracy``, measured on the replay samples it trains on."""
    d = disc(amp_obs.reshape(-1, amp_obs.shape[-1]))
    r_s = style_reward_of_output(d, cfg).reshape(task_rewards.shape)
    return r_s, mix_rewards(task_rewards, r_s, task_weight), (d < 0).float().mean().item()


def sample_reference(lib, n: int, num_amp_obs_steps: int, dt: float, rng: np.random.Generator) -> torch.Tensor:
    """``[n, amp_obs_dim]`` reference transitions for the discriminator (random clips by weight, times)."""
    return torch.from_numpy(lib.sample_amp_obs(n, num_amp_obs_steps, dt, rng))


def discriminator_round(disc: Discriminator, optimizer, ref: torch.Tensor, pol: torch.Tensor, cfg) -> dict:
    """One round of D updates on ``ref`` and ``pol`` (``[n·K, amp_obs_dim]`` each, K = ``cfg.batch_size``):
    the AMP normaliser takes both batches first, then one optimiser step per K-sized pair."""
    disc.amp_norm.update(torch.cat([ref, pol]))  # update first, then normalise (incl. this batch)
    k = cfg.batch_size
    return update_discriminator(disc, optimizer, ref.split(k), pol.split(k), cfg)


def iteration_samples(cfg) -> int:
    """Transitions per iteration: one rollout, ``train.steps_per_iteration × env.num_envs``."""
    return cfg.train.steps_per_iteration * cfg.env.num_envs


def disc_samples_per_round(cfg) -> int:
    """Policy transitions one D round trains on (and as many reference transitions)."""
    return cfg.amp.updates_per_iteration * cfg.amp.batch_size


def disc_samples_per_insert(cfg) -> float:
    """The sample-to-insert ratio of the D table: one round per iteration's batch (the replay service's limiter
    holds the cluster's D to it)."""
    return disc_samples_per_round(cfg) / iteration_samples(cfg)


def feature_replay(cfg, amp_dim: int) -> "PolicyFeatureReplay":
    """D's policy-feature replay, as both drivers build it: :func:`replay_capacity` transitions, the newest
    batch kept in order beside it."""
    return PolicyFeatureReplay(replay_capacity(cfg), amp_dim, cfg.amp.replay_keep_prob,
                               recent_capacity=iteration_samples(cfg))


def replay_capacity(cfg) -> int:
    """Transitions the policy-feature replay holds: ``amp.replay_iterations`` batches, or ``amp.replay_size``."""
    a = cfg.amp
    if a.replay_iterations is not None:
        return a.replay_iterations * iteration_samples(cfg)
    return a.replay_size


def mix_rewards(task_rewards: torch.Tensor, style_rewards: torch.Tensor, task_weight: float) -> torch.Tensor:
    """The reward PPO sees (paper Eq. 4): ``r = w_G · r_G + w_S · r_S`` with ``w_S = 1 − w_G``."""
    return task_weight * task_rewards + (1.0 - task_weight) * style_rewards


class PolicyFeatureReplay:
    """A fixed-size buffer of policy AMP features for the discriminator (paper §6.3).

    Guarantees: until full, every inserted sample is kept (FIFO order irrelevant); once full,
    each new sample replaces a uniformly random old one with probability ``keep_prob`` (so old
    policies stay represented). Besides it, the last ``recent_capacity`` inserted
    samples are all kept in order (the newest batch). :meth:`sample` draws ``recent_fraction`` of its
    samples uniformly from those and the rest uniformly from the buffer, with replacement, shuffled."""

    def __init__(self, capacity: int, dim: int, keep_prob: float, recent_capacity: int = 0):
        self.capacity, self.keep_prob = capacity, keep_prob
        self.data = torch.zeros((capacity, dim), dtype=torch.float32)
        self.size = 0
        self.recent = torch.zeros((recent_capacity, dim), dtype=torch.float32)
        self.recent_size = 0  # filled slots of the ring
        self.recent_head = 0  # next slot to write

    def insert(self, x: torch.Tensor, rng: np.random.Generator) -> None:
        x = x.reshape(-1, self.data.shape[1])
        free = self.capacity - self.size
        head, rest = x[:free], x[free:]
        self.data[self.size : self.size + len(head)] = head
        self.size += len(head)
        if len(rest):
            keep = rng.random(len(rest)) < self.keep_prob
            idx = rng.integers(0, self.capacity, size=int(keep.sum()))
            self.data[torch.from_numpy(idx)] = rest[torch.from_numpy(keep)]
        cap = len(self.recent)
        if cap:
            tail = x[-cap:]
            slots = (self.recent_head + torch.arange(len(tail))) % cap
            self.recent[slots] = tail
            self.recent_head = int((self.recent_head + len(tail)) % cap)
            self.recent_size = min(cap, self.recent_size + len(tail))

    def sample(self, n: int, rng: np.random.Generator, recent_fraction: float = 0.0) -> torch.Tensor:
        if self.size == 0:
            raise RuntimeError("replay buffer is empty")
        k = int(round(n * recent_fraction)) if self.recent_size else 0
        if k == 0:
            return self.data[torch.from_numpy(rng.integers(0, self.size, size=n))]
        old = self.data[torch.from_numpy(rng.integers(0, self.size, size=n - k))]
        new = self.recent[torch.from_numpy(rng.integers(0, self.recent_size, size=k))]
        return torch.cat([old, new])[torch.from_numpy(rng.permutation(n))]

    def state_dict(self) -> dict:
        # the ring as it lies (slots, head, size), so that a resumed run samples exactly the same rows
        return {"data": self.data[: self.size].clone(), "size": self.size, "recent": self.recent.clone(),
                "recent_head": self.recent_head, "recent_size": self.recent_size}

    def newest(self, n: int) -> torch.Tensor:
        """The last ``n`` (≤ ``recent_size``) inserted samples, oldest first."""
        return _ring_newest(self.recent, self.recent_head, n)

    def load_state_dict(self, s: dict) -> None:
        self.size = int(s["size"])
        self.data[: self.size] = s["data"]
        self.recent_size = self.recent_head = 0
        if "recent" not in s or not len(self.recent):  # a checkpoint from before the ring: it starts empty
            return
        if s["recent"].shape == self.recent.shape:
            self.recent.copy_(s["recent"])
            self.recent_head, self.recent_size = int(s["recent_head"]), int(s["recent_size"])
            return
        # resumed with another batch size: keep the newest samples that fit, oldest first
        saved = _ring_newest(s["recent"], int(s["recent_head"]), int(s["recent_size"]))[-len(self.recent):]
        self.recent[: len(saved)] = saved
        self.recent_size = len(saved)
        self.recent_head = len(saved) % len(self.recent)


def _ring_newest(ring: torch.Tensor, head: int, n: int) -> torch.Tensor:
    idx = (head - n + torch.arange(n)) % max(len(ring), 1)
    return ring[idx]


def update_discriminator(disc, optimizer, ref_batches, pol_batches, cfg) -> dict:
    """One optimiser step per (reference, policy) minibatch pair; returns averaged metrics."""
    sums: dict[str, float] = {}
    for ref, pol in zip(ref_batches, pol_batches):
        loss, m = disc_loss(disc, ref, pol, cfg)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        for k, v in m.items():
            sums[k] = sums.get(k, 0.0) + v
    n = max(1, len(ref_batches))
    return {k: v / n for k, v in sums.items()}
