"""The embedded trainer (``amprl train``): one process, no servers.

Each iteration (paper Algorithm 1): collect a rollout with the current policy → score it with the
discriminator (style reward) and mix with the task reward → put its AMP features in the replay
→ update D on reference vs replayed policy features → GAE → PPO update. The pieces live in
:mod:`amprl.algo`; this file only drives them, logs, and checkpoints.
"""

from __future__ import annotations

import logging
import shutil
import signal
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

from amprl.algo.amp import OverpowerMonitor, PolicyFeatureReplay, mix_rewards, style_reward, update_discriminator
from amprl.algo.gae import compute_gae
from amprl.algo.ppo import ppo_update
from amprl.algo.rollout import Rollout, collect_rollout
from amprl.checkpoint import load_checkpoint, save_checkpoint, to_numpy_tree
from amprl.config import Config, resume_changes
from amprl.env.env import CharacterEnv
from amprl.errors import AmprlError
from amprl.motion.library import MotionLibrary
from amprl.motion.sources import load_specs
from amprl.nn.models import Discriminator, GaussianPolicy, ValueNet
from amprl.nn.normalizer import RunningNorm
from amprl.run_folder import (CHECKPOINT, CONFIG, RunLock, append_history, check_new_run_folder, clear_run_files,
                              is_run_folder, reconcile_metrics, write_text_atomic)

log = logging.getLogger("amprl")


def build_env(cfg: Config, seed: int | None = None, num_envs: int | None = None) -> CharacterEnv:
    lib = MotionLibrary(load_specs(cfg.motion.clips), cfg.motion.weights)
    env_cfg = cfg.env if num_envs is None else cfg.env.model_copy(update={"num_envs": num_envs})
    return CharacterEnv(env_cfg, cfg.task, lib, seed=cfg.train.seed if seed is None else seed)


def mean_reference_action(env: CharacterEnv) -> np.ndarray:
    """The normalised action whose PD targets are the mean joint angles over all reference frames."""
    c = env.character
    dofs = np.concatenate([m.qpos[:, 7 : 7 + c.num_dof] for m in env.motion_lib.motions])
    mean = np.clip(dofs.mean(axis=0), c.dof_low, c.dof_high)
    return np.clip((mean - env.action_mid) / env.action_half, -0.95, 0.95)


def build_models(cfg: Config, env: CharacterEnv):
    obs_norm = RunningNorm(env.obs_dim)
    policy = GaussianPolicy(env.obs_dim, env.action_dim, tuple(cfg.ppo.hidden), cfg.ppo.log_std, cfg.ppo.learn_std, obs_norm,
                            initial_action=mean_reference_action(env))
    value = ValueNet(env.obs_dim, tuple(cfg.ppo.hidden), obs_norm)
    disc = Discriminator(env.amp_obs_dim, tuple(cfg.amp.hidden))
    return policy, value, disc


class Trainer:
    def __init__(self, cfg: Config, run_dir: str | Path):
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        torch.set_num_threads(cfg.train.torch_threads)
        torch.manual_seed(cfg.train.seed)
        self.env = build_env(cfg)
        self.policy, self.value, self.disc = build_models(cfg, self.env)
        p = cfg.ppo
        self.policy_opt = torch.optim.Adam([q for q in self.policy.parameters() if q.requires_grad], lr=p.policy_lr)
        self.value_opt = torch.optim.Adam(self.value.net.parameters(), lr=p.value_lr)
        self.disc_opt = torch.optim.Adam(self.disc.net.parameters(), lr=cfg.amp.learning_rate)
        self.replay = PolicyFeatureReplay(cfg.amp.replay_size, self.env.amp_obs_dim, cfg.amp.replay_keep_prob)
        self.rng = np.random.default_rng(cfg.train.seed + 1)
        self.gen = torch.Generator().manual_seed(cfg.train.seed + 2)
        w_g = cfg.amp.task_reward_weight
        self.task_weight = self.env.task.task_reward_weight if w_g is None else w_g
        self.monitor = OverpowerMonitor(cfg.amp.overpower_accuracy)
        self.iteration = 0
        self.samples = 0
        self.updates = 0
        self.incarnation = 0
        self.obs, _ = self.env.reset(seed=cfg.train.seed)
        self.policy.obs_norm.update(self.obs)

    # ---------------------------------------------------------------------------- pieces
    @property
    def policy_version(self) -> tuple[int, int]:
        return (self.incarnation, self.updates)

    def collect(self) -> Rollout:
        rollout, self.obs = collect_rollout(self.env, self.policy, self.obs, self.cfg.train.steps_per_iteration,
                                            self.gen, self.policy_version)
        return rollout

    def score(self, rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor]:
        """(style reward, total reward) ``[T, N]`` of a rollout under the current discriminator."""
        T, N = rollout.task_rewards.shape
        r_s = style_reward(self.disc, rollout.amp_obs.reshape(T * N, -1), self.cfg.amp).reshape(T, N)
        return r_s, mix_rewards(rollout.task_rewards, r_s, self.task_weight)

    def update_disc(self, rollout: Rollout) -> dict:
        a = self.cfg.amp
        pol = rollout.amp_obs.reshape(-1, rollout.amp_obs.shape[-1])
        self.replay.insert(pol, self.rng)
        n, k = a.updates_per_iteration, a.batch_size
        if n == 0:
            return {}
        lib, env = self.env.motion_lib, self.env
        ref = torch.from_numpy(lib.sample_amp_obs(n * k, env.cfg.num_amp_obs_steps, env.dt, self.rng))
        pol_b = self.replay.sample(n * k, self.rng)
        self.disc.amp_norm.update(torch.cat([ref, pol_b]))  # update first, then normalise (incl. this batch)
        m = update_discriminator(self.disc, self.disc_opt, ref.split(k), pol_b.split(k), a)
        m["disc_overpowering"] = float(self.monitor.update(m["disc_ref_accuracy"], m["disc_policy_accuracy"]))
        return m

    def ppo_batch(self, rollout: Rollout, rewards: torch.Tensor) -> tuple[dict, torch.Tensor]:
        """Flat PPO batch (obs, actions, log_probs, GAE advantages, TD(λ) returns) and V(s_t) ``[T, N]``."""
        T, N = rewards.shape
        flat = lambda x: x.reshape(T * N, *x.shape[2:])  # noqa: E731
        with torch.no_grad():
            values = self.value(flat(rollout.obs)).reshape(T, N)
            next_values = self.value(flat(rollout.next_obs)).reshape(T, N)
        adv, ret = compute_gae(rewards, values, next_values, rollout.terminated, rollout.truncated,
                               self.cfg.ppo.gamma, self.cfg.ppo.lam)
        batch = {"obs": flat(rollout.obs), "actions": flat(rollout.actions), "log_probs": flat(rollout.log_probs),
                 "advantages": flat(adv), "returns": flat(ret)}
        return batch, values

    def update_policy(self, rollout: Rollout, rewards: torch.Tensor) -> dict:
        batch, values = self.ppo_batch(rollout, rewards)
        m = ppo_update(self.policy, self.value, self.policy_opt, self.value_opt, batch, self.cfg.ppo, self.gen)
        self.policy.obs_norm.update(batch["obs"])  # for the next rollout (log-probs stay on-policy)
        self.updates += 1
        m["value_mean"] = values.mean().item()
        return m

    def train_iteration(self) -> dict:
        t0 = time.perf_counter()
        rollout = self.collect()
        t1 = time.perf_counter()
        r_style, rewards = self.score(rollout)
        m = self.update_disc(rollout)
        m.update(self.update_policy(rollout, rewards))
        t2 = time.perf_counter()
        self.iteration += 1
        self.samples += rollout.num_samples
        ep = rollout.episodes
        m.update({
            "iteration": self.iteration, "samples": self.samples, "policy_version": list(rollout.policy_version),
            "style_reward": r_style.mean().item(), "task_reward": rollout.task_rewards.mean().item(),
            "total_reward": rewards.mean().item(),
            "episode_length": float(np.mean(ep["length"])) if len(ep["length"]) else float("nan"),
            "episodes_ended": int(len(ep["length"])),
            "fall_rate": float(np.mean(ep["terminated"])) if len(ep["length"]) else float("nan"),
            "normalized_task_return": float(np.mean(ep["normalized_task_return"])) if len(ep["length"]) else float("nan"),
            "collect_seconds": t1 - t0, "update_seconds": t2 - t1,
            "samples_per_second": rollout.num_samples / (t2 - t0),
        })
        return m

    # ---------------------------------------------------------------------------- state
    def state_dict(self) -> dict:
        return {
            "config": self.cfg.model_dump(mode="json"),
            "policy": self.policy.state_dict(), "value": self.value.state_dict(), "disc": self.disc.state_dict(),
            "policy_opt": self.policy_opt.state_dict(), "value_opt": self.value_opt.state_dict(),
            "disc_opt": self.disc_opt.state_dict(), "replay": self.replay.state_dict(),
            "rng": self.rng.bit_generator.state, "torch_rng": self.gen.get_state(), "torch_global_rng": torch.get_rng_state(),
            "env": self.env.state_dict(), "obs": self.obs,
            "counters": {"iteration": self.iteration, "samples": self.samples, "updates": self.updates,
                         "incarnation": self.incarnation, "monitor_streak": self.monitor.streak},
        }

    def load_state_dict(self, s: dict) -> None:
        self.policy.load_state_dict(s["policy"])
        self.value.load_state_dict(s["value"])
        self.disc.load_state_dict(s["disc"])
        self.policy_opt.load_state_dict(s["policy_opt"])
        self.value_opt.load_state_dict(s["value_opt"])
        self.disc_opt.load_state_dict(s["disc_opt"])
        self.replay.load_state_dict(s["replay"])
        self.rng.bit_generator.state = s["rng"]
        self.gen.set_state(s["torch_rng"])
        torch.set_rng_state(s["torch_global_rng"])
        self.env.load_state_dict(to_numpy_tree(s["env"]))
        self.obs = s["obs"].numpy().copy()
        c = s["counters"]
        self.iteration, self.samples, self.updates = int(c["iteration"]), int(c["samples"]), int(c["updates"])
        self.incarnation = int(c["incarnation"]) + 1
        self.monitor.streak = int(c["monitor_streak"])
        self.apply_config()

    def apply_config(self) -> None:
        """After a checkpoint restore, the config wins over the two settings the state dicts carry:
        the optimisers' learning rates and the fixed action log-std. (Everything else is read from
        ``self.cfg`` each iteration, or was built from it.)"""
        cfg = self.cfg
        for opt, lr in ((self.policy_opt, cfg.ppo.policy_lr), (self.value_opt, cfg.ppo.value_lr),
                        (self.disc_opt, cfg.amp.learning_rate)):
            for group in opt.param_groups:
                group["lr"] = lr
        if not cfg.ppo.learn_std:
            with torch.no_grad():
                self.policy.log_std.fill_(cfg.ppo.log_std)

    def save(self) -> Path:
        return save_checkpoint(self.state_dict(), self.run_dir / CHECKPOINT)


@contextmanager
def new_run(cfg: Config, run_dir: Path, overwrite: bool = False):
    """Start a run in ``run_dir`` and hold its lock while the ``with`` body trains: yields the Trainer.

    Everything that can fail on bad input (the folder, the config, the clips) fails before anything is
    written; a folder this call created is removed again if the start fails."""
    run_dir = Path(run_dir)
    check_new_run_folder(run_dir, overwrite)
    trainer = Trainer(cfg, run_dir)  # loads the clips and builds the env: nothing written yet
    created = not run_dir.exists()
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise AmprlError(f"--out {run_dir}: cannot create the run folder ({e.strerror})") from None
    try:
        lock = RunLock(run_dir).acquire()
    except BaseException:
        if created:
            shutil.rmtree(run_dir, ignore_errors=True)
        raise
    try:
        try:
            if overwrite:
                clear_run_files(run_dir)
            write_text_atomic(run_dir / CONFIG, cfg.to_yaml())
            append_history(run_dir, "start", samples=0, iteration=0, overwrite=overwrite)
        except BaseException:
            if created:
                shutil.rmtree(run_dir, ignore_errors=True)
            raise
        yield trainer
    finally:
        lock.release()


@contextmanager
def resumed_run(run_dir: Path, overrides: list[str] | None = None):
    """Continue the run in ``run_dir`` from its checkpoint: yields ``(trainer, changes)``.

    The config is the folder's ``config.yaml`` plus ``overrides``; keys that differ from the config
    the checkpoint was trained with must be in :data:`amprl.config.RESUME_MAY_CHANGE` (else a
    one-line error, nothing written). Allowed changes are applied, written to ``config.yaml`` and
    recorded in ``history.jsonl``; metrics rows past the checkpoint are superseded."""
    run_dir = Path(run_dir)
    if not is_run_folder(run_dir):
        raise AmprlError(f"{run_dir}: not a run folder (no {CONFIG})")
    with RunLock(run_dir):
        cfg = Config.load(run_dir / CONFIG, overrides)
        state = load_checkpoint(run_dir / CHECKPOINT)
        try:
            saved = Config.model_validate(state["config"])
        except Exception as e:
            raise AmprlError(f"{run_dir / CHECKPOINT}: its saved config is not valid for this amprl: {e}") from None
        changes = resume_changes(saved, cfg)
        trainer = Trainer(cfg, run_dir)
        trainer.load_state_dict(state)
        superseded = reconcile_metrics(run_dir, trainer.iteration)
        write_text_atomic(run_dir / CONFIG, cfg.to_yaml())
        append_history(run_dir, "resume", samples=trainer.samples, iteration=trainer.iteration,
                       incarnation=trainer.incarnation, superseded_metrics_rows=superseded,
                       changes={k: {"old": o, "new": n} for k, (o, n) in changes.items()})
        yield trainer, changes


class StopFlag:
    """First Ctrl-C: finish the current iteration, checkpoint, stop. Second: stop at once."""

    def __init__(self):
        self.stop = False
        self._old = None

    def __enter__(self):
        def handler(signum, frame):
            if self.stop:
                raise KeyboardInterrupt
            self.stop = True
            log.warning("Ctrl-C: finishing this iteration, then saving a checkpoint (Ctrl-C again to abort)")

        self._old = signal.signal(signal.SIGINT, handler)
        return self

    def __exit__(self, *exc):
        signal.signal(signal.SIGINT, self._old)
        return False


def run_training(trainer: Trainer, max_samples: int, logger, progress) -> str:
    """Iterate until ``max_samples``; checkpoint every ``checkpoint_every`` iterations and at the end."""
    cfg = trainer.cfg.train
    reason = "max_samples"
    with StopFlag() as flag:
        while trainer.samples < max_samples:
            m = trainer.train_iteration()
            logger.log(m)
            progress.update(m, max_samples)
            if trainer.iteration % cfg.checkpoint_every == 0:
                trainer.save()
            if flag.stop:
                reason = "interrupted"
                break
    trainer.save()
    return reason
