"""Style termination: end an episode when the discriminator's style reward stays low.

The paper names the optimum it prevents: a character that stays up but does not imitate (front-flip).
ProtoMotions can end such episodes early; here an episode ends, as a fall does (no bootstrap), once
its style reward has been below ``amp.style_termination_reward`` for ``amp.style_termination_steps``
control steps in a row. The reward is the one PPO will see: the scoring discriminator's on the
transition just taken (the driver keeps ``disc`` current). Off by default.
"""

from __future__ import annotations

import numpy as np
import torch

from amprl.algo.amp import style_reward
from amprl.algo.rollout import Step
from amprl.config import AmpConfig
from amprl.nn.models import Discriminator


class StyleTermination:
    def __init__(self, disc: Discriminator, cfg: AmpConfig, num_envs: int):
        if cfg.style_termination_reward is None:
            raise ValueError("amp.style_termination_reward is not set")
        self.disc, self.cfg = disc, cfg
        self.low_steps = np.zeros(num_envs, dtype=np.int64)
        self.ended = 0  # episodes ended so far (the driver reads and resets it)

    def __call__(self, step: Step) -> np.ndarray:
        device = next(self.disc.parameters()).device
        r = style_reward(self.disc, torch.as_tensor(step.info["amp_obs"], device=device), self.cfg).cpu().numpy()
        low = r < self.cfg.style_termination_reward
        done = step.terminated | step.truncated
        self.low_steps = np.where(low & ~done, self.low_steps + 1, 0)
        ids = np.flatnonzero(self.low_steps >= self.cfg.style_termination_steps)
        self.low_steps[ids] = 0
        self.ended += len(ids)
        return ids

    def take_ended(self) -> int:
        """Episodes ended since the last call."""
        n, self.ended = self.ended, 0
        return n

    def state_dict(self) -> dict:
        return {"low_steps": self.low_steps.copy()}

    def load_state_dict(self, s: dict) -> None:
        self.low_steps[:] = np.asarray(s["low_steps"])
