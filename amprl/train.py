"""The embedded trainer (``amprl train``): one process, no servers.

Each iteration (paper Algorithm 1): collect a rollout with the current policy → score it with the
discriminator (style reward) and mix with the task reward → put its AMP features in the replay
→ update D on reference vs replayed policy features → GAE → PPO update. The pieces live in
:mod:`amprl.algo`; this file only drives them, logs, and checkpoints.
"""

from __future__ import annotations

import json
import logging
import signal
import time
from pathlib import Path

import numpy as np
import torch

from amprl.algo.amp import OverpowerMonitor, PolicyFeatureReplay, mix_rewards, style_reward, update_discriminator
from amprl.algo.gae import compute_gae
from amprl.algo.ppo import ppo_update
from amprl.algo.rollout import Rollout, collect_rollout
from amprl.checkpoint import load_checkpoint, save_checkpoint, to_numpy_tree
from amprl.config import Config
from amprl.env.env import CharacterEnv
from amprl.errors import AmprlError
from amprl.motion.library import MotionLibrary
from amprl.motion.sources import load_specs
from amprl.nn.models import Discriminator, GaussianPolicy, ValueNet
from amprl.nn.normalizer import RunningNorm

log = logging.getLogger("amprl")
CHECKPOINT = "checkpoint.pt"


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

    def save(self) -> Path:
        return save_checkpoint(self.state_dict(), self.run_dir / CHECKPOINT)


def start_run(cfg: Config, run_dir: Path) -> Trainer:
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(cfg.to_yaml())
    return Trainer(cfg, run_dir)


def resume_run(run_dir: Path, overrides: list[str] | None = None) -> Trainer:
    cfg_path = run_dir / "config.yaml"
    if not cfg_path.exists():
        raise AmprlError(f"{run_dir}: not a run folder (no config.yaml)")
    cfg = Config.load(cfg_path, overrides)
    state = load_checkpoint(run_dir / CHECKPOINT)
    trainer = Trainer(cfg, run_dir)
    trainer.load_state_dict(state)
    (run_dir / "config.yaml").write_text(cfg.to_yaml())
    return trainer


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


class MetricsLogger:
    """JSONL metrics file + TensorBoard events in the run folder."""

    def __init__(self, run_dir: Path):
        from torch.utils.tensorboard import SummaryWriter

        self.jsonl = open(run_dir / "metrics.jsonl", "a", buffering=1)
        self.tb = SummaryWriter(str(run_dir / "tb"))

    def log(self, m: dict) -> None:
        self.jsonl.write(json.dumps(m) + "\n")
        step = m["samples"]
        for k, v in m.items():
            if isinstance(v, (int, float)) and k not in ("samples",) and np.isfinite(v):
                self.tb.add_scalar(k, v, step)

    def close(self) -> None:
        self.jsonl.close()
        self.tb.close()
