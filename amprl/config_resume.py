"""What ``amprl train --resume`` may change in a run's config, and the check (used by :mod:`amprl.run_open`)."""

from __future__ import annotations

from amprl.config import ClusterConfig, Config
from amprl.errors import ConfigError

# What ``amprl train --resume RUN --set key=value`` may change. These take effect from the next
# iteration (learning rates are written into the restored optimisers); every other key shapes the
# networks, the env's state, the observation layout, the clips or the RNG streams saved in the
# checkpoint, and a change to it is refused (start a new run instead).
RESUME_MAY_CHANGE = frozenset({
    "ppo.log_std", "ppo.gamma", "ppo.lam", "ppo.clip", "ppo.epochs", "ppo.minibatch_size", "ppo.policy_lr",
    "ppo.value_lr", "ppo.value_loss_weight", "ppo.bound_loss_weight", "ppo.max_grad_norm", "ppo.normalize_advantages",
    "ppo.off_policy_weight_clip",
    "amp.learning_rate", "amp.updates_per_iteration", "amp.batch_size", "amp.grad_penalty", "amp.logit_reg",
    "amp.weight_decay", "amp.replay_keep_prob", "amp.current_batch_fraction", "amp.style_reward_scale", "amp.task_reward_weight",
    "amp.unseen_accuracy_band", "amp.strength_patience", "amp.style_termination_reward",
    "amp.style_termination_steps",
    "train.steps_per_iteration", "train.max_samples", "train.checkpoint_every", "train.torch_threads",
    "train.overlap", "train.precision",  # (checkpoints are fp32 whatever the precision: a run resumes under another)
    "env.episode_steps", "env.episode_steps_start", "env.episode_anneal_samples", "env.episode_anneal_power",
    "amp.steps_per_batch",
    # where the env runs: checkpoints hold the C backend's per-env state whichever backend or loop wrote
    # them (tests/unit/test_warp_backend.py, test_warp_device_loop.py), so a GPU run resumes on a CPU and back
    "env.backend", "env.warp_device", "env.warp_loop",
    *(f"cluster.{k}" for k in ClusterConfig.model_fields),  # where the services run is not part of the state
})


def flatten(data: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in data.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def resume_changes(saved: Config, new: Config) -> dict[str, tuple]:
    """``{key: (saved value, new value)}`` of every key that differs; raises on one that may not change."""
    a, b = flatten(saved.model_dump(mode="json")), flatten(new.model_dump(mode="json"))
    changes = {k: (a[k], b[k]) for k in a if a[k] != b[k]}
    for k, (old, new_v) in changes.items():
        if k not in RESUME_MAY_CHANGE:
            raise ConfigError(f"{k} cannot change on resume (the run was trained with {old!r}, asked for {new_v!r}); "
                              "start a new run with --out instead")
    if "ppo.log_std" in changes and new.ppo.learn_std:
        raise ConfigError("ppo.log_std cannot change on resume when ppo.learn_std is true (it is a trained parameter)")
    return changes


