"""Generalised advantage estimation with the termination / truncation distinction.

At a step that ended an episode by **termination**, the next state is terminal: no bootstrap.
At a step that ended by **truncation** (time limit), the next state is not terminal: bootstrap
from V(s_T), the value of the last observation (``info["final_obs"]``), not of the reset state.
"""

from __future__ import annotations

import torch


def compute_gae(rewards, values, next_values, terminated, truncated, gamma: float, lam: float):
    """All inputs ``[T, N]``: r_t, V(s_t), V(s_{t+1}) (the *pre-reset* next state), and the flags.

    Returns ``(advantages, returns)`` ``[T, N]`` with ``returns = advantages + values`` (TD(λ) targets)."""
    T = rewards.shape[0]
    not_term = 1.0 - terminated.float()
    not_done = 1.0 - (terminated | truncated).float()
    deltas = rewards + gamma * not_term * next_values - values
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(rewards[0])
    for t in range(T - 1, -1, -1):
        last = deltas[t] + gamma * lam * not_done[t] * last
        adv[t] = last
    return adv, adv + values
