"""Collection overlapped with the update (the embedded trainer, ``train.overlap``).

While the learner updates on rollout k, a background thread collects rollout k+1 with a copy of the policy
from before that update, so every rollout after the first is one policy update old when it trains (lag 1,
the decoupled PPO objective of :mod:`amprl.algo.ppo`, as the cluster learner's ``max_policy_lag`` 1). A
thread is enough: MuJoCo's steps and torch's kernels release the GIL (measured on this box: 64 envs of
physics and 20 bf16 Adam steps took 0.27 s and 0.44 s alone, 0.42 s together). The two sides share no
mutable state: the collector owns the env, the behaviour copy and the action-noise stream; the learner the
networks, their optimisers, the replay and its streams — so a run is deterministic whatever the threads'
timing.

Thread budget on a box of C cores: the collector one (its torch ops run in its own thread, on small
batches), the learner ``min(train.torch_threads, C − 1)`` torch threads (at least 1).
"""

from __future__ import annotations

import os
import time
from concurrent.futures import Future, ThreadPoolExecutor

from amprl.config import Config
from amprl.errors import ConfigError


def available_cores() -> int:
    """Cores this process may run on (its affinity mask: ``taskset`` and cgroup pinning count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # (not Linux)
        return os.cpu_count() or 1


def resolve_overlap(cfg: Config, device_loop: bool, style_termination: bool, cores: int | None = None) -> tuple[bool, str]:
    """(overlap on?, why) for ``train.overlap``; ``true`` where it cannot run is a one-line error."""
    mode, cores = cfg.train.overlap, available_cores() if cores is None else cores
    blocker = ("the Warp device loop runs the env on the device (env.warp_loop)" if device_loop else
               "style termination reads the discriminator the update is training (amp.style_termination_reward)"
               if style_termination else None)
    if mode is False:
        return False, "train.overlap=false"
    if blocker is not None:
        if mode is True:
            raise ConfigError(f"train.overlap=true cannot run here: {blocker}; set train.overlap=false or auto")
        return False, f"auto: {blocker}"
    if mode == "auto" and cores < 2:
        return False, f"auto: {cores} core available"
    return True, f"{'auto: ' if mode == 'auto' else ''}{cores} cores"


def learner_threads(cfg: Config, overlap: bool, cores: int | None = None) -> int:
    """Torch threads of the learner: ``train.torch_threads``, less the collector's core when overlapping."""
    cores = available_cores() if cores is None else cores
    return max(1, min(cfg.train.torch_threads, cores - 1)) if overlap else cfg.train.torch_threads


class BackgroundCollector:
    """One rollout at a time in a background thread: :meth:`start` it, :meth:`result` waits for it."""

    def __init__(self):
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="amprl-collector")
        self._future: Future | None = None

    @property
    def busy(self) -> bool:
        return self._future is not None

    def start(self, collect, *args) -> None:
        if self._future is not None:
            raise RuntimeError("a rollout is already being collected")

        def timed():
            t = time.perf_counter()
            return collect(*args), time.perf_counter() - t

        self._future = self._pool.submit(timed)

    def result(self):
        """(what ``collect`` returned, the seconds it took); re-raises its exception."""
        future, self._future = self._future, None
        if future is None:
            raise RuntimeError("no rollout is being collected")
        return future.result()

    def close(self) -> None:
        if self._future is not None:
            self._future.cancel()
            self._future = None
        self._pool.shutdown(wait=True)
