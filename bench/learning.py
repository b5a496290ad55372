"""Learning benchmark: a fixed wall-clock budget of the embedded trainer on the real DeepMimic walk.

    python bench/learning.py --minutes 20 --out bench/results/learning

* trains with the default config on ``$AMPRL_FIXTURES/deepmimic/motions/humanoid3d_walk.txt``
  (style task) for ``--minutes`` of wall clock, checkpointing as it goes;
* evaluates (``amprl.eval.evaluate``: deterministic, 16 episodes) the freshly initialised policy
  and the final one, and a uniformly random policy for the episode-length baseline;
* measures the learner's update throughput (PPO epochs over one 4096-sample rollout, samples/s)
  against a bare torch forward+backward+Adam of the same policy and value networks on the same
  minibatches, side by side in this run (``learner_update_ratio``);
* writes ``result.json`` and ``curves.png`` into ``--out`` and prints the JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import torch

from amprl.config import Config
from amprl.eval import evaluate
from amprl.plot import plot_run
from amprl.run_folder import MetricsLogger
from amprl.train import new_run


def learner_throughput(trainer, repeats: int = 3) -> dict:
    """PPO update samples/s vs a bare forward+backward+Adam loop of the same nets and batches."""
    from amprl.algo.ppo import ppo_update

    rollout = trainer.collect()
    _, rewards, _ = trainer.score(rollout)
    batch, _ = trainer.ppo_batch(rollout, rewards)
    B = batch["obs"].shape[0]
    cfg = trainer.cfg.ppo
    policy, value = trainer.policy, trainer.value
    state = ({k: v.clone() for k, v in policy.state_dict().items()}, {k: v.clone() for k, v in value.state_dict().items()})
    popt = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=cfg.policy_lr)
    vopt = torch.optim.Adam(value.net.parameters(), lr=cfg.value_lr)
    samples = cfg.epochs * B
    best_ppo = best_bare = 0.0
    gen = torch.Generator().manual_seed(0)
    for _ in range(repeats):
        t0 = time.perf_counter()
        ppo_update(policy, value, popt, vopt, batch, cfg, gen)
        best_ppo = max(best_ppo, samples / (time.perf_counter() - t0))
        t0 = time.perf_counter()
        for _ in range(cfg.epochs):
            perm = torch.randperm(B, generator=gen)
            for s in range(0, B, cfg.minibatch_size):
                idx = perm[s : s + cfg.minibatch_size]
                loss = policy.mean(batch["obs"][idx]).square().mean() + value(batch["obs"][idx]).square().mean()
                popt.zero_grad()
                vopt.zero_grad()
                loss.backward()
                popt.step()
                vopt.step()
        best_bare = max(best_bare, samples / (time.perf_counter() - t0))
    policy.load_state_dict(state[0])
    value.load_state_dict(state[1])
    return {"learner_update_samples_per_s": round(best_ppo, 1), "bare_torch_samples_per_s": round(best_bare, 1),
            "learner_update_ratio": round(best_ppo / best_bare, 3)}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=20.0, help="wall-clock training budget")
    p.add_argument("--out", type=Path, default=Path("bench/results/learning"), help="run folder and results")
    p.add_argument("--episodes", type=int, default=16, help="evaluation episodes at start and end")
    p.add_argument("--set", dest="overrides", action="append", default=[], help="config override section.key=value")
    a = p.parse_args()
    fixtures = Path(os.environ.get("AMPRL_FIXTURES", Path(__file__).resolve().parents[2] / "shared" / "fixtures"))
    clip = fixtures / "deepmimic" / "motions" / "humanoid3d_walk.txt"
    cfg = Config.load(overrides=[f'motion.clips=["{clip}"]', *a.overrides])
    with new_run(cfg, a.out, overwrite=True) as trainer:
        run(a, trainer)


def run(a, trainer):
    trainer.save()
    start_eval = evaluate(a.out, episodes=a.episodes)
    rng = np.random.default_rng(0)
    dof = trainer.env.action_dim
    random_eval = evaluate(a.out, episodes=a.episodes, policy_override=lambda o: rng.uniform(-1, 1, (len(o), dof)))
    throughput = learner_throughput(trainer)
    logger = MetricsLogger(a.out)
    t0 = time.perf_counter()
    first = None
    while time.perf_counter() - t0 < a.minutes * 60:
        m = trainer.train_iteration()
        first = first or m
        logger.log(m)
        if trainer.iteration % 10 == 0:
            trainer.save()
            print(f"{(time.perf_counter() - t0) / 60:5.1f} min  it {m['iteration']}  samples {m['samples']:,}  "
                  f"ep.len {m['episode_length']:.1f}  style {m['style_reward']:.3f}", flush=True)
    trainer.save()
    logger.close()
    end_eval = evaluate(a.out, episodes=a.episodes)
    plot_run(a.out, a.out / "curves.png")
    dacc = lambda m: 0.5 * (m["disc_ref_accuracy"] + m["disc_policy_accuracy"])  # noqa: E731
    result = {
        "minutes": a.minutes, "samples": trainer.samples, "iterations": trainer.iteration,
        "samples_per_s": round(trainer.samples / (time.perf_counter() - t0), 1),
        "random_policy": random_eval, "start": start_eval, "end": end_eval,
        "disc_accuracy_first_iteration": dacc(first), "disc_accuracy_last_iteration": dacc(m),
        "episode_length_vs_random": round(end_eval["episode_length"] / random_eval["episode_length"], 2),
        **throughput, "torch_threads": torch.get_num_threads(),
    }
    (a.out / "result.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
