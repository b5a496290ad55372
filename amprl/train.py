"""The embedded trainer (``amprl train``): one process, no servers.

Each iteration (paper Algorithm 1): collect a rollout with the current policy → score it with the
discriminator (style reward) and mix with the task reward → put its AMP features in the replay
→ update D on reference vs replayed policy features → GAE → PPO update. The pieces live in
:mod:`amprl.algo`; this file only drives them, logs, and checkpoints.
"""

from __future__ import annotations

import copy
import logging
import time
from contextlib import contextmanager
from pathlib import Path

import torch

from amprl import seeds
from amprl.algo.agent import AMPAgent
from amprl.algo.amp import feature_replay
from amprl.algo.lag import policy_lag
from amprl.algo.overlap import BackgroundCollector, learner_threads, resolve_overlap
from amprl.algo.ppo import ppo_batch
from amprl.algo.rollout import (Rollout, collect_device_rollout, collect_rollout, rollout_from_state, rollout_state)
from amprl.algo.style_termination import StyleTermination
from amprl.builder import build_env, model_dims
from amprl.checkpoint import save_checkpoint, to_numpy_tree
from amprl.config import Config
from amprl.env.curriculum import apply_time_limit
from amprl.env.device_loop import make_device_loop
from amprl.nn.precision import describe_precision
from amprl.run_folder import CHECKPOINT, run_config_path
from amprl.run_open import resume_run, start_run

log = logging.getLogger("amprl")


def restore_generator(gen: torch.Generator, state: torch.Tensor, name: str) -> None:
    """``gen.set_state(state)``; a state saved by a generator on another device (a run moved between CPU and
    GPU, and so between env loops) cannot be set: the stream continues from a seed derived from it."""
    try:
        gen.set_state(state)
    except RuntimeError:
        gen.manual_seed(int(torch.as_tensor(state, dtype=torch.uint8).to(torch.int64).sum()) * 1_000_003 % (2**63))
        log.warning("the checkpoint's %s stream was drawn on another device than %s: it continues from a new stream",
                    name, gen.device)


class Trainer:
    """Drives :class:`amprl.algo.agent.AMPAgent` on its own env: collect → score → D step → policy step."""

    def __init__(self, cfg: Config, run_dir: str | Path, device: str = "cpu"):
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        torch.set_num_threads(cfg.train.torch_threads)
        self.env = build_env(cfg)
        self.dims = model_dims(cfg, self.env.character)
        self.device = torch.device(device)
        self.agent = AMPAgent(cfg, self.dims, self.env.motion_lib, self.device)
        self.policy, self.value, self.disc = self.agent.policy, self.agent.value, self.agent.disc
        self.terminator = (StyleTermination(self.disc, cfg.amp, cfg.env.num_envs)
                           if cfg.amp.style_termination_reward is not None else None)
        self.replay = feature_replay(cfg, self.dims.amp_obs_dim)
        self.rng = self.agent.rng  # one stream for the replay and D's reference samples (the replay's order)
        self.obs, _ = self.env.reset(seed=cfg.train.seed)
        # The policy the env runs (the action-noise stream is on the host either way): the learner's own, or a
        # copy refreshed after every update, as an actor's is: on the CPU with train.rollout_policy=host, and
        # always when collection overlaps the update (the collector's policy must not change under it).
        host_copy = self.device.type != "cpu" and cfg.train.rollout_policy == "host"
        # env.warp_loop=device: the env's whole step on the Warp device, the action noise too (no host copy per step)
        self.loop = make_device_loop(self.env, cfg, torch.device("cpu") if host_copy else self.device, self.terminator)
        self.overlap, self.overlap_reason = resolve_overlap(cfg, self.loop is not None, self.terminator is not None)
        torch.set_num_threads(learner_threads(cfg, self.overlap))
        self.behaviour = self.policy
        if host_copy or self.overlap:
            self.behaviour = copy.deepcopy(self.policy).to("cpu" if host_copy else self.device)
        self.collector = BackgroundCollector() if self.overlap else None
        self.pending: Rollout | None = None  # collected by the last policy version, not trained on yet
        self.pending_seconds = 0.0  # (how long its collection took)
        noise_device = self.loop.device if self.loop is not None else "cpu"
        self.gen = torch.Generator(device=noise_device).manual_seed(seeds.stream(cfg.train.seed, seeds.ACTION_NOISE))
        if self.loop is not None:
            self.obs = self.loop.observe()
        self.iteration = 0
        self.samples = 0
        self.incarnation = 0
        # The observation normaliser first learns from the first rollout (after its update), as in the
        # cluster, where the learner never sees an env: both drivers start from the same state.

    # ---------------------------------------------------------------------------- pieces
    @property
    def behaviour_device(self) -> torch.device:
        return next(self.behaviour.parameters()).device

    @property
    def updates(self) -> int:
        return self.agent.updates

    @property
    def task_weight(self) -> float:
        return self.agent.task_weight

    @property
    def policy_version(self) -> tuple[int, int]:
        return (self.incarnation, self.updates)

    def collect(self) -> Rollout:
        """A rollout by the current policy (the behaviour copy refreshed first)."""
        self.sync_behaviour()
        return self._collect(self.policy_version)

    def _collect(self, version: tuple[int, int]) -> Rollout:
        """A rollout by the behaviour policy as it is, which is the policy of ``version`` (the collector's call)."""
        apply_time_limit(self.env, self.cfg, version[1])  # the curriculum's limit for this policy version
        if self.loop is not None:
            rollout, self.obs = collect_device_rollout(self.loop, self.behaviour, self.obs,
                                                       self.cfg.train.steps_per_iteration, self.gen, version)
            return rollout
        rollout, self.obs = collect_rollout(self.env, self.behaviour, self.obs, self.cfg.train.steps_per_iteration,
                                            self.gen, version, terminate=self.terminator)
        return rollout.to(self.device)

    def score(self, rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor, float]:
        """(style reward, total reward) ``[T, N]`` of a rollout under the current discriminator, and
        that D's accuracy on these (unseen) policy transitions."""
        return self.agent.score(rollout.amp_obs, rollout.task_rewards)

    def update_disc(self, rollout: Rollout) -> dict:
        """The embedded D side of an iteration: the batch into the replay, then D's round on it."""
        self.replay.insert(rollout.amp_obs.reshape(-1, rollout.amp_obs.shape[-1]).cpu(), self.rng)  # (host replay)
        n = self.agent.disc_samples_per_round
        if n == 0:
            return {}
        ref = self.agent.reference(n)  # (drawn before the replay's sample: one stream, this order)
        return self.agent.disc_step(self.replay.sample(n, self.rng, self.cfg.amp.current_batch_fraction), ref)

    def ppo_batch(self, rollout: Rollout, rewards: torch.Tensor) -> tuple[dict, torch.Tensor]:
        """The flat PPO batch and V(s_t) the policy step would train on (for tests and benchmarks)."""
        return ppo_batch(self.value, rollout, rewards, self.cfg.ppo)

    def learn(self, rollout: Rollout) -> dict:
        """The agent's iteration on ``rollout`` with the embedded D round; a rollout of an older policy version
        (overlap) trains with the decoupled objective. The behaviour copy is refreshed by the caller."""
        lag = policy_lag(rollout.policy_version, self.policy_version)
        lags = None if lag == 0 else torch.full((rollout.num_samples,), lag, dtype=torch.long)
        same = self.behaviour_device == self.device and self.behaviour.bf16 == self.policy.bf16
        m = self.agent.iteration(rollout, lambda: self.update_disc(rollout), lags, same_numerics=same)
        return {**m, "policy_lag": lag}

    def sync_behaviour(self) -> None:
        if self.behaviour is not self.policy:
            self.behaviour.load_state_dict({k: v.cpu() for k, v in self.policy.state_dict().items()})

    def train_iteration(self) -> dict:
        """One iteration: take a rollout (the one collected during the last update, or collect it now), score
        it, D's round, the policy step; when overlapping, the next rollout is collected meanwhile."""
        t0 = time.perf_counter()
        rollout, collect_seconds = self.pending, self.pending_seconds
        if rollout is None:
            rollout = self.collect()
            collect_seconds = time.perf_counter() - t0
        self.pending = None
        t1 = time.perf_counter()
        # The next rollout, by this policy version, trains one update old. It is collected after the last iteration
        # too, and kept in the checkpoint: a run stopped at max_samples and resumed continues exactly.
        # (the behaviour copy is this version already: synced by collect(), after the last update, or on load)
        ahead = self.collector is not None
        if ahead:
            self.collector.start(self._collect, self.policy_version)
        m = self.learn(rollout)
        t2 = time.perf_counter()
        if ahead:
            self.pending, self.pending_seconds = self.collector.result()
        t3 = time.perf_counter()
        self.sync_behaviour()  # (after every update, as an actor's copy)
        self.iteration += 1
        self.samples += rollout.num_samples
        m.update({"iteration": self.iteration, "samples": self.samples, **self.style_terminations(),
                  **self.loop_counters(), "collect_seconds": collect_seconds, "update_seconds": t2 - t1,
                  "collect_wait_seconds": (t1 - t0) + (t3 - t2), "overlap": ahead,
                  "samples_per_second": rollout.num_samples / (t3 - t0), "wall_time": time.time()})
        return m

    def describe(self) -> str:
        """The start-up line of how this trainer runs: precision, overlap and threads."""
        if self.overlap:
            how = (f"overlap on ({self.overlap_reason}): the next rollout is collected (1 core) while the update runs "
                   f"({torch.get_num_threads()} torch thread(s)); it trains one update old (decoupled PPO)")
        else:
            how = f"overlap off ({self.overlap_reason}); {torch.get_num_threads()} torch thread(s)"
        return f"{describe_precision(self.cfg.train.precision, self.device)}\n{how}"

    def close(self) -> None:
        if self.collector is not None:
            self.collector.close()

    def loop_counters(self) -> dict:
        return {} if self.loop is None else {"reset_states_reused": self.loop.reused_reset_states}

    def style_terminations(self) -> dict:
        if self.terminator is None:
            return {}
        return {"style_terminations": self.terminator.take_ended()}

    # ---------------------------------------------------------------------------- state
    def state_dict(self) -> dict:
        a = self.agent
        extra = {} if self.terminator is None else {"style_termination": self.terminator.state_dict()}
        if self.loop is not None:
            self.loop.push()  # the device loop's buffers into the host env, whose checkpoint holds them
            extra["device_loop_rng"] = self.loop.gen.get_state()
        return {**extra,
            "config": self.cfg.model_dump(mode="json"), **a.policy_state(), **a.disc_state(),
            "replay": self.replay.state_dict(),
            **({} if self.pending is None else {"pending_rollout": rollout_state(self.pending),
                                                 "pending_seconds": self.pending_seconds}),
            "rng": self.rng.bit_generator.state, "torch_rng": self.gen.get_state(),
            "torch_ppo_rng": a.ppo_gen.get_state(), "torch_global_rng": torch.get_rng_state(),
            "env": self.env.state_dict(), "obs": torch.as_tensor(self.obs).cpu(),
            "counters": {"iteration": self.iteration, "samples": self.samples, "updates": a.updates,
                         "incarnation": self.incarnation, **a.strength_counters()},
        }

    def load_state_dict(self, s: dict) -> None:
        a = self.agent
        a.load_policy_state(s)
        a.load_disc_state(s)
        self.replay.load_state_dict(s["replay"])
        self.rng.bit_generator.state = s["rng"]
        restore_generator(self.gen, s["torch_rng"], "action-noise")
        a.ppo_gen.set_state(s["torch_ppo_rng"])
        torch.set_rng_state(s["torch_global_rng"])
        self.env.load_state_dict(to_numpy_tree(s["env"]))
        if self.terminator is not None and "style_termination" in s:
            self.terminator.load_state_dict(to_numpy_tree(s["style_termination"]))
        self.obs = s["obs"].numpy().copy()
        if "pending_rollout" in s:  # collected during the last update before the checkpoint: trained next
            self.pending = rollout_from_state(to_numpy_tree(s["pending_rollout"])).to(self.device)
            self.pending_seconds = float(s.get("pending_seconds", 0.0))
        if self.loop is not None:
            self.loop.pull()
            if "device_loop_rng" in s:
                restore_generator(self.loop.gen, s["device_loop_rng"], "device loop's")
            self.obs = torch.as_tensor(self.obs, device=self.loop.device)
        c = s["counters"]
        self.iteration, self.samples, a.updates = int(c["iteration"]), int(c["samples"]), int(c["updates"])
        a.rounds = self.iteration if self.cfg.amp.updates_per_iteration > 0 else 0
        self.incarnation = int(c["incarnation"]) + 1
        a.load_strength_counters(c)
        a.restore_config_settings()
        self.sync_behaviour()

    def save(self) -> Path:
        return save_checkpoint(self.state_dict(), self.run_dir / CHECKPOINT)


def new_run(cfg: Config, run_dir: Path, overwrite: bool = False, device: str = "cpu"):
    """Start a run in ``run_dir`` and hold its lock while the ``with`` body trains: yields the Trainer
    (:func:`amprl.run_open.start_run`: nothing is written until the clips have loaded)."""
    return start_run(cfg, run_dir, lambda: Trainer(cfg, run_dir, device), overwrite, device=device)


@contextmanager
def resumed_run(run_dir: Path, overrides: list[str] | None = None, device: str = "cpu"):
    """Continue the run in ``run_dir`` from its checkpoint: yields ``(trainer, changes)``.

    The config is the folder's ``config.yaml`` plus ``overrides``; keys that differ from the config
    the checkpoint was trained with must be in :data:`amprl.config_resume.RESUME_MAY_CHANGE` (else a
    one-line error, nothing written); :func:`amprl.run_open.resume_run` has the rest."""
    run_dir = Path(run_dir)
    cfg = Config.load_run(run_config_path(run_dir), overrides)

    def build(state: dict) -> Trainer:
        trainer = Trainer(cfg, run_dir, device)
        trainer.load_state_dict(state)
        return trainer

    with resume_run(run_dir, cfg, build, device=device) as opened:
        yield opened
