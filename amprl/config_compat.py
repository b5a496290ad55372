"""How a config saved by an older amprl reads today: keys added since (their old meaning) and keys removed since
(the retired options). :mod:`amprl.config` applies both when it loads a run folder's config."""

from __future__ import annotations

from amprl.errors import ConfigError

# Keys added after runs had been saved whose default is not what those runs trained with: the value a
# run folder's config.yaml without the key means (Config.load_run).
RUN_CONFIG_BEFORE = {
    "train.precision": "fp32",  # 2026-12-20: fp32 until then
    "train.overlap": False,  # 2026-12-20: collection and update in turn until then
    "env.world_root": False,  # 2026-12-23: the heading frame until then (since 2026-12-24 the task's by default)
}

# Options removed after they were measured and not adopted (docs/changelog.md has the measurement that retired
# each): the value whose behaviour amprl now always has (ANY: the option did nothing at the kept setting), the
# value a saved config without the key meant (it predates the key), and why it went. A run folder's config that
# holds one is read without it; if it held another value the run trained differently: it still evaluates and
# renders (with a warning), it does not resume. A config file or --set that names one is refused.
ANY = object()
RETIRED: dict[str, tuple[object, object, str]] = {
    "amp.target_policy_accuracy": (None, None, "steering D's step size oscillated: walk 0.149 m vs 0.109 m at 3M"),
    "amp.lr_adapt_rate": (ANY, ANY, "it tuned amp.target_policy_accuracy, retired with it"),
    "amp.lr_scale_bounds": (ANY, ANY, "it bounded amp.target_policy_accuracy, retired with it"),
    "amp.optimizer": ("sgd", "adam", "Adam for D: walk 0.131 m vs SGD's 0.085 m at 1.46M"),
    "amp.replay_fifo": (False, False, "never measured"),
    "amp.overpower_accuracy": (ANY, ANY, "it set only a warning, on D's accuracy over its own training batches, that "
                               "fired in every run under the defaults, whose D is above 0.99 from ~1M samples in the "
                               "runs that imitate best"),
    "motion.reference_poses": ("as_recorded", "as_recorded", "clamping clips into the joint ranges did not lower "
                               "the pose error on spinkick, backflip or roll"),
    "task.observe_goal": (True, True, "an ablation (the goal observation's worth), measured once"),
    "task.zero_reward_unless_advancing": (True, False, "Eq. 11 as written paid a character at rest; the Zombie "
                                          "policy learned to stand"),
    "env.contact_rich_exemption": ("clip", "episode", "the whole-episode exemption let the obstacles policy "
                                   "earn its return lying down"),
}


def _same(a, b) -> bool:
    return a is ANY or (list(a) == list(b) if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) else a == b)


def strip_retired(data: dict) -> dict:
    """Remove the retired keys from a saved config ``data`` (in place); → the ones whose value differs from
    what amprl now does (a key an older saved config lacks means what it meant before the key existed)."""
    older = "config_version" not in data
    differs = {}
    for key, (kept, before, _) in RETIRED.items():
        section, name = key.split(".")
        sec = data.get(section)
        if not isinstance(sec, dict):
            continue
        value = sec.pop(name) if name in sec else before if older else kept
        if not _same(kept, value):
            differs[key] = value
    return differs


def refuse_retired(data: dict, where: str) -> None:
    for key, (_, _, why) in RETIRED.items():
        section, name = key.split(".")
        if isinstance(data.get(section), dict) and name in data[section]:
            raise ConfigError(f"{where}: {key} was removed ({why}; docs/changelog.md)")
