"""The AMP algorithm as one object over PPO: what every driver calls (MimicKit's ``AMPAgent``, rsl_rl's
``AMPPPO`` are the pattern).

:class:`AMPAgent` owns the networks, their optimisers and the random streams of the learning step, and
every decision that is the algorithm:

* **scoring order** — a batch is scored by a D that has not trained on it: :meth:`scoring_disc_round`
  says which D round that is (the embedded trainer's D has done one round per earlier batch);
* **the reward mix** and the policy step — :meth:`score` (style reward, ``r = w_G·r_G + w_S·r_S``,
  D's accuracy on the unseen batch), then :meth:`policy_step` (GAE → PPO, the decoupled objective for
  lagged samples, the observation normaliser after the update);
* **the D step** — :meth:`disc_step` (reference samples drawn here, vs the policy samples it is given:
  what D sees is the driver's replay of policy features, :class:`amprl.algo.amp.PolicyFeatureReplay`);
* **lag** — :func:`amprl.algo.lag.policy_lag`, the one definition (drivers call it directly);
* **state** — the pieces of a checkpoint (:meth:`policy_state`, :meth:`disc_state` and their loaders);
* **the iteration** — :meth:`iteration` runs those in order on one batch and assembles its metrics row.

The embedded trainer and the learner service both call :meth:`iteration` (the trainer's D round inside it,
the learner's D round being the discriminator service's, which calls :meth:`disc_step` on its samples);
each service builds only the side it trains (``train_policy`` / ``train_disc``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from amprl.algo.amp import disc_samples_per_round, discriminator_round, sample_reference, score_transitions
from amprl.algo.health import StrengthMonitor
from amprl.algo.ppo import add_proximal_log_probs, policy_round, ppo_batch
from amprl.algo.rollout import rollout_metrics
from amprl.builder import (build_disc_optimizer, build_models, build_policy_optimizers, restore_config_settings,
                           set_learning_rates, task_reward_weight)
from amprl.config import Config
from amprl.env.curriculum import version_time_limit
from amprl.nn.precision import set_precision
from amprl import seeds



class AMPAgent:
    def __init__(self, cfg: Config, dims, lib, device: str | torch.device = "cpu", train_policy: bool = True,
                 train_disc: bool = True):
        self.cfg, self.dims, self.lib = cfg, dims, lib
        self.device = torch.device(device)
        torch.manual_seed(cfg.train.seed)  # the same initial networks in every driver
        self.policy, self.value, self.disc = (m.to(self.device) for m in build_models(cfg, dims, lib))
        self.precision = set_precision((self.policy, self.value, self.disc), cfg.train.precision, self.device)
        self.policy_opt = self.value_opt = self.disc_opt = None
        if train_policy:
            self.policy_opt, self.value_opt = build_policy_optimizers(cfg, self.policy, self.value)
        if train_disc:
            self.disc_opt = build_disc_optimizer(cfg, self.disc)
        self.rng = np.random.default_rng(seeds.stream(cfg.train.seed, seeds.DISC))
        self.ppo_gen = torch.Generator().manual_seed(seeds.stream(cfg.train.seed, seeds.PPO))
        self.task_weight = task_reward_weight(cfg)
        self.strength = StrengthMonitor(tuple(cfg.amp.unseen_accuracy_band), cfg.amp.strength_patience)
        self.updates = 0  # policy updates (the policy version's second part)
        self.rounds = 0  # D rounds

    # ------------------------------------------------------------------------------ the algorithm
    @staticmethod
    def scoring_disc_round(iteration: int, newest_round: int) -> int:
        """The D round that scores batch ``iteration`` (0-based): the newest one that has not trained on it.
        The embedded D has done exactly one round per earlier batch; a D that is behind is used as it is."""
        return min(newest_round, iteration)

    def iteration(self, rollout, disc_round: Callable[[], dict] | None = None, lags: torch.Tensor | None = None,
                  same_numerics: bool = False) -> dict:
        """One AMP iteration on a batch, in the one order every driver uses (paper Algorithm 1):

        1. score the batch with the D that has not trained on it (the style reward, mixed with the task's);
        2. ``disc_round()``: the D side's part (the embedded trainer inserts the batch into its replay and takes
           D's round; the cluster learner reports the D service's newest round, trained elsewhere);
        3. the policy step (GAE → PPO; ``lags``/``same_numerics`` as in :meth:`policy_step`);
        4. the metrics row: the rollout's numbers, D's accuracy on the unseen batch, D strength, the time limit
           the batch was collected under. A driver adds only its own timings and counters."""
        r_style, rewards, unseen_acc = self.score(rollout.amp_obs, rollout.task_rewards)
        m = disc_round() if disc_round is not None else {}
        m.update(self.policy_step(rollout, rewards, lags, same_numerics))
        m.update({**rollout_metrics(rollout, r_style, rewards), "unseen_policy_accuracy": unseen_acc,
                  **self.strength_health(r_style, unseen_acc),
                  "time_limit": version_time_limit(self.cfg, rollout.policy_version[1])})
        return m

    def score(self, amp_obs: torch.Tensor, task_rewards: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, float]:
        """(style reward, the reward PPO sees) shaped like ``task_rewards``, and the scoring D's accuracy on
        these policy transitions (unseen by it)."""
        return score_transitions(self.disc, amp_obs, task_rewards, self.task_weight, self.cfg.amp)

    def strength_health(self, style_rewards: torch.Tensor, unseen_accuracy: float) -> dict:
        """The D-strength part of a scored batch's metrics row: the style reward's spread over the batch, the share
        of its transitions whose style reward is 0 (saturated), and the :class:`StrengthMonitor` state (+1 too
        strong: above amp.unseen_accuracy_band and saturated on most of the batch; −1 too weak; 0 neither)."""
        # LSGAN's clip: r_S = 0 where D <= -1 (or >= 3): those transitions give the policy no gradient
        zero = (style_rewards <= 0).float().mean().item()
        return {"style_reward_std": style_rewards.std().item() if style_rewards.numel() > 1 else 0.0,
                "style_reward_zero_fraction": zero, "unseen_strength_state": self.strength.update(unseen_accuracy, zero)}

    def policy_step(self, rollout, rewards: torch.Tensor, lags: torch.Tensor | None = None,
                    same_numerics: bool = False) -> dict:
        """GAE → PPO on one ``[T, N]`` rollout with its mixed rewards. ``lags`` ``[T·N]``: policy updates
        between each sample's behaviour policy and this one (lagged samples train with the decoupled
        objective; None or all 0: the standard one). ``same_numerics``: the behaviour log-probs were computed
        at this policy's precision on its device (the embedded trainer's own policy or copy), so a bf16
        policy need not recompute its fresh samples' anchors (they are bit-equal, tests/unit/test_precision.py);
        else a bf16 policy does (an actor's may be fp32, or on another device)."""
        batch, values = ppo_batch(self.value, rollout, rewards, self.cfg.ppo)
        anchor_fresh = self.policy.bf16 and not same_numerics
        if lags is not None or anchor_fresh:
            lag = lags.to(self.device) if lags is not None else torch.zeros(len(batch["obs"]), dtype=torch.long,
                                                                             device=self.device)
            batch = add_proximal_log_probs(self.policy, batch, lag, anchor_fresh=anchor_fresh)
        m = policy_round(self.policy, self.value, self.policy_opt, self.value_opt, batch, self.cfg.ppo, self.ppo_gen)
        self.updates += 1
        m["value_mean"] = values.mean().item()
        return m

    def reference(self, n: int) -> torch.Tensor:
        """``[n, amp_obs_dim]`` reference transitions of the clips, drawn from the agent's D stream."""
        return sample_reference(self.lib, n, self.cfg.env.num_amp_obs_steps, 1.0 / self.cfg.env.control_hz, self.rng)

    def disc_step(self, pol: torch.Tensor, ref: torch.Tensor | None = None) -> dict:
        """One D round: ``pol`` ``[n, amp_obs_dim]`` policy features against n reference transitions
        (``ref``, drawn by the caller when its own draws share the stream, else drawn here)."""
        ref = self.reference(len(pol)) if ref is None else ref
        pol = pol.to(self.device)
        m = discriminator_round(self.disc, self.disc_opt, ref.to(self.device), pol, self.cfg.amp)
        self.rounds += 1
        return {**m, "disc_learning_rate": self.disc_opt.param_groups[0]["lr"]}

    @property
    def disc_samples_per_round(self) -> int:
        return disc_samples_per_round(self.cfg)

    # ------------------------------------------------------------------------------ state
    def policy_state(self) -> dict:
        return {"policy": self.policy.state_dict(), "value": self.value.state_dict(),
                "policy_opt": self.policy_opt.state_dict(), "value_opt": self.value_opt.state_dict()}

    def load_policy_state(self, s: dict) -> None:
        self.policy.load_state_dict(s["policy"])
        self.value.load_state_dict(s["value"])
        self.policy_opt.load_state_dict(s["policy_opt"])
        self.value_opt.load_state_dict(s["value_opt"])

    def strength_counters(self) -> dict:
        return {"strength_streak": self.strength.streak, "strength_state": self.strength.state}

    def load_strength_counters(self, c: dict) -> None:
        self.strength.streak = int(c.get("strength_streak", 0))  # (checkpoints from before the monitor: 0)
        self.strength.state = int(c.get("strength_state", 0))

    def disc_state(self) -> dict:
        return {"disc": self.disc.state_dict(), "disc_opt": self.disc_opt.state_dict()}

    def load_disc_state(self, s: dict) -> None:
        self.disc.load_state_dict(s["disc"])
        self.disc_opt.load_state_dict(s["disc_opt"])

    def restore_config_settings(self) -> None:
        """After a restore the config wins: learning rates, the fixed action log-std."""
        if self.policy_opt is not None:
            restore_config_settings(self.cfg, self.policy, self.policy_opt, self.value_opt, self.disc_opt)
        else:
            set_learning_rates(self.cfg, disc_opt=self.disc_opt)
