"""Style termination: end an episode when the discriminator's style reward stays low.

The paper names the optimum it prevents: a character that stays up but does not imitate (front-flip).
ProtoMotions can end such episodes early; here an episode ends, as a fall does (no bootstrap), once
its style reward has been below ``amp.style_termination_reward`` for ``amp.style_termination_steps``
control steps in a row. The reward is the one PPO will see: the scoring discriminator's on the
transition just taken (the driver keeps ``disc`` current). Off by default.

One rule for both env loops: :meth:`end_mask` on tensors (the device loop calls it inside its step, on
the device), ``__call__`` on a host :class:`~amprl.algo.rollout.Step`.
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
        self.low_steps = torch.zeros(num_envs, dtype=torch.int64)  # on the env loop's device (to())
        self.ended = torch.zeros((), dtype=torch.int64)  # episodes ended so far (the driver reads and resets it)

    def to(self, device) -> "StyleTermination":
        self.low_steps, self.ended = self.low_steps.to(device), self.ended.to(device)
        return self

    def end_mask(self, amp_obs: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """The envs ``[N]`` (bool) whose running episodes end now, from the step's transitions ``amp_obs``
        and the episodes that ended by themselves (``done``)."""
        r = style_reward(self.disc, amp_obs.to(next(self.disc.parameters()).device), self.cfg).to(amp_obs.device)
        low = r < self.cfg.style_termination_reward
        self.low_steps = torch.where(low & ~done, self.low_steps + 1, 0)
        end = self.low_steps >= self.cfg.style_termination_steps
        self.low_steps = torch.where(end, 0, self.low_steps)
        self.ended += end.sum()
        return end

    def __call__(self, step: Step) -> np.ndarray:
        done = torch.as_tensor(step.terminated | step.truncated)
        return np.flatnonzero(self.end_mask(torch.as_tensor(step.info["amp_obs"]), done).numpy())

    def take_ended(self) -> int:
        """Episodes ended since the last call."""
        n = int(self.ended)
        self.ended.zero_()
        return n

    def state_dict(self) -> dict:
        return {"low_steps": self.low_steps.cpu().numpy().copy()}

    def load_state_dict(self, s: dict) -> None:
        self.low_steps = torch.as_tensor(np.asarray(s["low_steps"]), dtype=torch.int64, device=self.low_steps.device)
