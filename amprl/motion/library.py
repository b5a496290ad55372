"""MotionLibrary: several clips with weights; random times, states and AMP observations.

``amp_obs`` of ``num_steps`` consecutive states spaced by the control step ``dt`` is the
reference side of the discriminator: for the default ``num_steps = 2`` a row is
``[Φ(s_t), Φ(s_{t+dt})]`` (oldest state first), exactly as the env builds the policy side.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from amprl.character import Character, load_character
from amprl.errors import AmprlError, MotionFormatError
from amprl.features import amp_feature_dim, amp_features
from amprl.motion.motion import Motion
from amprl.state import KinematicState, state_from_qpos_qvel


class MotionLibrary:
    def __init__(self, motions: Sequence[Motion], weights: Sequence[float] | None = None, character: Character | None = None,
                 world_root: bool = False):
        if not motions:
            raise AmprlError("a motion library needs at least one clip")
        self.character = character or load_character(motions[0].character)
        for m in motions:
            if m.character != self.character.spec.name:
                raise MotionFormatError(m.source or m.name, f"clip is for '{m.character}', library is for '{self.character.spec.name}'")
        w = np.ones(len(motions)) if weights is None else np.asarray(weights, dtype=np.float64)
        if w.shape != (len(motions),) or not np.all(np.isfinite(w)) or (w < 0).any() or w.sum() <= 0:
            raise AmprlError(f"motion weights must be {len(motions)} non-negative numbers with a positive sum, got {list(w)}")
        self.motions = list(motions)
        self.weights = w / w.sum()
        self.lengths = np.array([m.length for m in motions])
        self.world_root = world_root  # Φ's root rotation and velocities in world axes (env.world_root, amprl.features)

    @classmethod
    def from_paths(cls, paths: Sequence[str | Path], weights=None, character: Character | None = None,
                   world_root: bool = False) -> "MotionLibrary":
        from amprl.motion.io import load_motion

        character = character or load_character()
        return cls([load_motion(p, character) for p in paths], weights, character, world_root)

    def __len__(self) -> int:
        return len(self.motions)

    @property
    def amp_feature_dim(self) -> int:
        return amp_feature_dim(self.character)

    def sample_motions(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return rng.choice(len(self.motions), size=n, p=self.weights)

    def sample_times(self, motion_ids: np.ndarray, rng: np.random.Generator, *, tail: float = 0.0) -> np.ndarray:
        """Uniform times in ``[0, length - tail]`` of each clip (``tail`` leaves room for a history)."""
        span = np.maximum(self.lengths[motion_ids] - tail, 0.0)
        return rng.random(len(motion_ids)) * span

    def state(self, motion_ids: np.ndarray, times: np.ndarray) -> KinematicState:
        """States at ``times`` ``[N]`` of clips ``motion_ids`` ``[N]``; each field ``[N, ...]``."""
        qpos, qvel = self.qpos_qvel(motion_ids, times)
        return state_from_qpos_qvel(self.character, qpos, qvel)

    def qpos_qvel(self, motion_ids: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        motion_ids = np.asarray(motion_ids)
        times = np.asarray(times, dtype=np.float64)
        qpos = np.empty((len(times), self.character.nq))
        qvel = np.empty((len(times), self.character.nv))
        for i in np.unique(motion_ids):  # a loop over clips, vectorised over samples
            sel = motion_ids == i
            qpos[sel], qvel[sel] = self.motions[i].qpos_qvel_at(times[sel])
        return qpos, qvel

    def amp_obs(self, motion_ids: np.ndarray, times: np.ndarray, num_steps: int, dt: float) -> np.ndarray:
        """``[N, num_steps · Φ_dim]``: Φ at ``times, times+dt, …`` (oldest first)."""
        n = len(times)
        offsets = np.arange(num_steps) * dt
        t = (np.asarray(times)[:, None] + offsets[None, :]).reshape(-1)
        ids = np.repeat(np.asarray(motion_ids), num_steps)
        phi = amp_features(self.character, self.state(ids, t), self.world_root)
        return phi.reshape(n, num_steps * phi.shape[-1])

    def sample_amp_obs(self, n: int, num_steps: int, dt: float, rng: np.random.Generator) -> np.ndarray:
        """A reference batch for the discriminator: random clips (by weight) and times."""
        ids = self.sample_motions(n, rng)
        times = self.sample_times(ids, rng, tail=(num_steps - 1) * dt)
        return self.amp_obs(ids, times, num_steps, dt)
