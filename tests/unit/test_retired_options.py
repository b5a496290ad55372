"""Retired options (amprl.config.RETIRED, docs/changelog.md): refused when asked for, dropped from the run folders
that hold them, and a run that trained with another value than amprl now uses evaluates but does not resume."""

from __future__ import annotations

import logging

import pytest
import yaml

from amprl.config import RETIRED, Config
from amprl.errors import AmprlError, ConfigError

TINY = ["env.num_envs=4", "train.steps_per_iteration=8", "ppo.hidden=[32]", "amp.hidden=[32]", "train.torch_threads=1",
        "train.overlap=false"]


@pytest.mark.parametrize("key", sorted(RETIRED))
def test_a_set_or_config_file_naming_a_retired_option_is_one_line_naming_it(key, tmp_path):
    with pytest.raises(ConfigError, match=f"--set: {key} was removed .*docs/changelog.md"):
        Config.load(overrides=[f"{key}=1"])
    section, name = key.split(".")
    (tmp_path / "c.yaml").write_text(yaml.safe_dump({section: {name: 1}}))
    with pytest.raises(ConfigError, match=f"c.yaml: {key} was removed"):
        Config.load(tmp_path / "c.yaml")


def saved_run(tmp_path, edit):
    """A trained run folder whose config.yaml and checkpoint were written by an amprl that had the options."""
    from amprl.checkpoint import load_checkpoint, save_checkpoint
    from amprl.run_folder import CHECKPOINT, CONFIG
    from amprl.train import new_run

    run = tmp_path / "run"
    with new_run(Config.load(overrides=TINY), run) as tr:
        tr.train_iteration()
        tr.save()
    d = yaml.safe_load((run / CONFIG).read_text())
    edit(d)
    (run / CONFIG).write_text(yaml.safe_dump(d))
    state = load_checkpoint(run / CHECKPOINT)
    edit(state["config"])
    save_checkpoint(state, run / CHECKPOINT)
    return run


def as_before(d):  # the kept values, as a run folder of 2026-12-20 held them
    d.pop("config_version")
    d["amp"].update(optimizer="sgd", target_policy_accuracy=None, lr_adapt_rate=0.02, replay_fifo=False)
    d["env"]["contact_rich_exemption"] = "clip"
    d["task"].update(observe_goal=True, zero_reward_unless_advancing=True)
    d["motion"]["reference_poses"] = "as_recorded"


def test_a_run_folder_holding_the_kept_values_loads_and_resumes(tmp_path):
    from amprl.train import resumed_run

    run = saved_run(tmp_path, as_before)
    assert Config.load_run(run / "config.yaml").retired == {}
    with resumed_run(run, ["train.max_samples=64"]) as (tr, changes):
        assert list(changes) == ["train.max_samples"] and tr.train_iteration()["iteration"] == 2


def test_a_run_that_trained_otherwise_evaluates_with_a_warning_and_refuses_to_resume(tmp_path, caplog):
    from amprl.eval import evaluate
    from amprl.train import resumed_run

    def adam(d):
        as_before(d)
        d["amp"]["optimizer"] = "adam"

    run = saved_run(tmp_path, adam)
    with caplog.at_level(logging.WARNING, logger="amprl"):
        assert evaluate(run, episodes=1, max_steps=5)["episode_length"] > 0
    assert "amp.optimizer='adam'" in caplog.text
    with pytest.raises(AmprlError, match="trained with amp.optimizer='adam'.*cannot be resumed"):
        with resumed_run(run):
            pass


def test_an_older_config_without_a_key_means_what_amprl_did_before_the_key(tmp_path):
    d = Config.load().model_dump(mode="json")
    d.pop("config_version")  # a config saved before the retirement, and before amp.optimizer existed: Adam
    assert Config.from_saved(d).retired == {"amp.optimizer": "adam", "task.zero_reward_unless_advancing": False,
                                            "env.contact_rich_exemption": "episode"}
    assert Config.from_saved(Config.load().model_dump(mode="json")).retired == {}  # today's: none
