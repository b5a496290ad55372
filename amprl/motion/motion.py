"""A clip on our character: qpos/qvel over time, with time-based sampling, looping and velocities.

Velocities (one method for every source format, so reference velocities always agree with the
poses they come from):

* root linear velocity and joint (hinge) velocities: ``np.gradient`` over the frame *times*
  (second-order central differences, valid for irregular frame spacing; one-sided at the ends);
* root angular velocity: the rotation vector of ``q[t+1]·q[t-1]⁻¹`` over ``t[t+1]-t[t-1]``
  (one-sided ``q[t+1]·q[t]⁻¹`` at the ends), in world, stored in qvel in the root's local frame
  as MuJoCo expects.

Sampling at arbitrary times interpolates linearly between the two neighbouring frames (slerp for
the root orientation). ``wrap`` clips repeat, the root shifted each cycle by the horizontal
start→end displacement; ``none`` clips clamp to [0, length].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from amprl import rotations as rot
from amprl.character import Character
from amprl.errors import MotionFormatError
from amprl.motion.raw import RawClip
from amprl.motion.retarget import retarget
from amprl.state import KinematicState, state_from_qpos_qvel


def compute_qvel(times: np.ndarray, qpos: np.ndarray) -> np.ndarray:
    """qvel ``[T, nv]`` from qpos ``[T, nq]`` sampled at ``times`` (see module docstring)."""
    T = len(times)
    nv = qpos.shape[1] - 1
    qvel = np.zeros((T, nv))
    qvel[:, 0:3] = np.gradient(qpos[:, 0:3], times, axis=0)
    qvel[:, 6:] = np.gradient(qpos[:, 7:], times, axis=0)
    q = rot.normalize(qpos[:, 3:7])
    nxt = np.minimum(np.arange(T) + 1, T - 1)
    prv = np.maximum(np.arange(T) - 1, 0)
    dq = rot.mul(q[nxt], rot.conj(q[prv]))
    w_world = rot.log(dq) / (times[nxt] - times[prv])[:, None]
    qvel[:, 3:6] = rot.rotate_inv(q, w_world)
    return qvel


@dataclass
class Motion:
    name: str
    times: np.ndarray  # [T] s, times[0] == 0, strictly increasing
    qpos: np.ndarray  # [T, nq]
    qvel: np.ndarray  # [T, nv]
    loop: str  # "wrap" | "none"
    source: str = ""
    character: str = "humanoid"

    def __post_init__(self):
        self.times = np.asarray(self.times, dtype=np.float64)
        self.qpos = np.asarray(self.qpos, dtype=np.float64)
        self.qvel = np.asarray(self.qvel, dtype=np.float64)
        if len(self.times) < 2:
            raise MotionFormatError(self.source or self.name, f"a motion needs at least 2 frames, got {len(self.times)}")
        if np.any(np.diff(self.times) <= 0) or self.times[0] != 0:
            raise MotionFormatError(self.source or self.name, "frame times must start at 0 and strictly increase", field="times")

    @classmethod
    def from_raw(cls, raw: RawClip, character: Character, name: str | None = None) -> "Motion":
        qpos = retarget(raw, character)
        return cls(
            name=name or raw.path.stem,
            times=raw.times,
            qpos=qpos,
            qvel=compute_qvel(raw.times, qpos),
            loop=raw.loop,
            source=str(raw.path),
            character=character.spec.name,
        )

    @property
    def num_frames(self) -> int:
        return len(self.times)

    @property
    def length(self) -> float:
        return float(self.times[-1])

    @property
    def fps(self) -> float:
        return (self.num_frames - 1) / self.length

    @property
    def cycle_offset(self) -> np.ndarray:
        """Horizontal root displacement per cycle of a ``wrap`` clip (zero for ``none``)."""
        off = self.qpos[-1, 0:3] - self.qpos[0, 0:3]
        off[2] = 0.0
        return off if self.loop == "wrap" else np.zeros(3)

    def qpos_qvel_at(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Interpolated qpos ``[N, nq]`` and qvel ``[N, nv]`` at times ``t`` ``[N]`` (s)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        L = self.length
        if self.loop == "wrap":
            cycles = np.floor(t / L)
            phase = t - cycles * L
        else:
            cycles = np.zeros_like(t)
            phase = np.clip(t, 0.0, L)
        i0 = np.clip(np.searchsorted(self.times, phase, side="right") - 1, 0, self.num_frames - 2)
        i1 = i0 + 1
        w = np.clip((phase - self.times[i0]) / (self.times[i1] - self.times[i0]), 0.0, 1.0)
        a, b = self.qpos[i0], self.qpos[i1]
        qpos = a + w[:, None] * (b - a)
        qpos[:, 3:7] = rot.slerp(a[:, 3:7], b[:, 3:7], w)
        qpos[:, 0:3] += cycles[:, None] * self.cycle_offset
        qvel = self.qvel[i0] + w[:, None] * (self.qvel[i1] - self.qvel[i0])
        return qpos, qvel

    def state_at(self, character: Character, t) -> KinematicState:
        qpos, qvel = self.qpos_qvel_at(t)
        return state_from_qpos_qvel(character, qpos, qvel)

    def resampled(self, fps: float) -> "Motion":
        """The clip sampled at a uniform rate ``fps`` (velocities recomputed from the new frames)."""
        n = max(2, int(round(self.length * fps)) + 1)
        times = np.linspace(0.0, self.length, n)
        qpos, _ = self.qpos_qvel_at(np.minimum(times, np.nextafter(self.length, 0)) if self.loop == "wrap" else times)
        qpos[-1] = self.qpos[-1]
        return Motion(self.name, times, qpos, compute_qvel(times, qpos), self.loop, self.source, self.character)
