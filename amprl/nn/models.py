"""Policy, value and discriminator networks: MLPs of 1024-512 ReLU (paper §6.2).

Each network owns the normaliser of its input, so a saved or exported model is self-contained:
``policy(obs_raw)`` normalises inside.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from amprl.nn.normalizer import RunningNorm
from amprl.nn.precision import mlp_forward


def mlp(inp: int, hidden: tuple[int, ...], out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    d = inp
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    layers.append(nn.Linear(d, out))
    return nn.Sequential(*layers)


class GaussianPolicy(nn.Module):
    """a ~ N(μ(s), diag(σ²)); log σ fixed at ``log_std`` unless ``learn_std``.

    Every network here has ``bf16`` (default False, not saved): its hidden layers under bf16 autocast,
    its output fp32 (:mod:`amprl.nn.precision`; the drivers set it from ``train.precision``)."""

    bf16 = False

    def __init__(self, obs_dim: int, act_dim: int, hidden=(1024, 512), log_std: float = -2.9, learn_std: bool = False,
                 obs_norm: RunningNorm | None = None, initial_action=None):
        super().__init__()
        self.obs_norm = obs_norm or RunningNorm(obs_dim)
        self.mean_net = mlp(obs_dim, hidden, act_dim)
        # Start (almost) constant at ``initial_action``: the trainer passes the mean reference pose, so
        # the untrained policy holds a plausible pose instead of the middle of every joint range
        # (knees bent 80°, hips flexed 40°), which falls at once.
        nn.init.uniform_(self.mean_net[-1].weight, -0.01, 0.01)
        with torch.no_grad():
            self.mean_net[-1].bias.copy_(torch.as_tensor(0.0 if initial_action is None else initial_action,
                                                         dtype=torch.float32).expand(act_dim))
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std)), requires_grad=learn_std)

    def mean(self, obs: torch.Tensor) -> torch.Tensor:
        return mlp_forward(self.mean_net, self.obs_norm(obs), self.bf16)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, generator: torch.Generator | None = None,
            deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """(action ``[B, A]``, its log-probability ``[B]``): a sample with ``generator``, or the mean.
        The mean is computed where the policy is; noise, action and log-probability are made where ``obs``
        is (a host ``obs`` keeps the host action-noise stream, whichever device the policy is on)."""
        mu = self.mean(obs.to(self.log_std.device)).to(obs.device)
        log_std = self.log_std.to(obs.device)
        if deterministic:
            a = mu
        else:
            a = mu + log_std.exp() * torch.randn(mu.shape, generator=generator, device=obs.device)
        return a, gaussian_log_prob(mu, log_std, a)

    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return gaussian_log_prob(self.mean(obs), self.log_std, actions)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:  # deterministic action (for export / eval)
        return self.mean(obs)


def gaussian_log_prob(mu: torch.Tensor, log_std: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    var = torch.exp(2 * log_std)
    return (-((act - mu) ** 2) / (2 * var) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


class ValueNet(nn.Module):
    bf16 = False

    def __init__(self, obs_dim: int, hidden=(1024, 512), obs_norm: RunningNorm | None = None):
        super().__init__()
        self.obs_norm = obs_norm or RunningNorm(obs_dim)
        self.net = mlp(obs_dim, hidden, 1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return mlp_forward(self.net, self.obs_norm(obs), self.bf16).squeeze(-1)


class Discriminator(nn.Module):
    """D(φ) on the normalised AMP features of ``num_amp_obs_steps`` consecutive states; scalar."""

    bf16 = False

    def __init__(self, amp_obs_dim: int, hidden=(1024, 512)):
        super().__init__()
        self.amp_norm = RunningNorm(amp_obs_dim)
        self.net = mlp(amp_obs_dim, hidden, 1)

    @property
    def logit_layer(self) -> nn.Linear:
        return self.net[-1]

    def forward_normalized(self, z: torch.Tensor) -> torch.Tensor:
        return mlp_forward(self.net, z, self.bf16).squeeze(-1)

    def forward(self, amp_obs: torch.Tensor) -> torch.Tensor:
        return self.forward_normalized(self.amp_norm(amp_obs))
