"""One core's samples/s and where an iteration's time goes, for whichever amprl is on ``sys.path``.

    python bench/phases.py --iterations 6 [--set KEY=VALUE ...] --json

Run by ``bench/throughput.py`` in a subprocess pinned to one core, once per tree (today's main in a git
worktree, and this tree), so it touches only what both trees have: ``Trainer.train_iteration`` and the
module functions each phase goes through, wrapped with timers:

* ``physics``: ``CharacterEnv._simulate`` (MuJoCo steps and the state read-back);
* ``rollout_policy``: ``GaussianPolicy.act`` (the behaviour policy's forward and its noise);
* ``env_other``: the rest of the collection (observations, Φ, rewards, resets, the rollout's buffers);
* ``score``: D's forward on the batch (style reward); ``disc_update``: D's optimiser steps;
* ``ppo_batch``: V(s), V(s') and GAE; ``ppo_update``: the PPO minibatch epochs;
* ``other``: the rest (normaliser updates, the replay, metrics).

The first iteration is a warm-up and is not counted.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

TIMES: dict[str, float] = defaultdict(float)


def timed(owner, name: str, phase: str) -> None:
    fn = getattr(owner, name)

    def wrapper(*args, **kwargs):
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            TIMES[phase] += time.perf_counter() - t

    setattr(owner, name, wrapper)


def instrument() -> None:
    import amprl.algo.agent as agent
    import amprl.algo.amp as amp
    import amprl.algo.ppo as ppo
    from amprl.env.env import CharacterEnv
    from amprl.nn.models import GaussianPolicy

    timed(CharacterEnv, "_simulate", "physics")
    timed(GaussianPolicy, "act", "rollout_policy")
    timed(agent, "score_transitions", "score")
    timed(amp, "update_discriminator", "disc_update")
    timed(agent, "ppo_batch", "ppo_batch")
    timed(ppo, "ppo_update", "ppo_update")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=6, help="timed iterations (after one warm-up)")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    import torch

    import amprl
    from amprl.config import Config
    from amprl.train import Trainer

    instrument()
    cfg = Config.load(overrides=["train.torch_threads=1", *a.set])
    trainer = Trainer(cfg, "/nonexistent-run-folder")
    # (a warm-up iteration; the trainer writes nothing unless it is asked to save)
    trainer.train_iteration()
    TIMES.clear()
    collect = 0.0
    t0 = time.perf_counter()
    samples0 = trainer.samples
    for _ in range(a.iterations):
        m = trainer.train_iteration()
        collect += m["collect_seconds"]
    wall = time.perf_counter() - t0
    samples = trainer.samples - samples0
    phases = dict(TIMES)
    phases["env_other"] = collect - phases.get("physics", 0.0) - phases.get("rollout_policy", 0.0)
    phases["other"] = wall - sum(phases.values())
    out = {"samples_per_second": samples / wall, "wall_seconds": wall, "samples": samples,
           "seconds_per_iteration": wall / a.iterations, "phase_seconds_per_iteration":
           {k: v / a.iterations for k, v in phases.items()}, "torch": torch.__version__,
           "cores": sorted(os.sched_getaffinity(0)), "precision": getattr(trainer.agent, "precision", "fp32"),
           "amprl": str(Path(amprl.__file__).parent), "torch_threads": torch.get_num_threads()}
    print(json.dumps(out) if a.json else json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
