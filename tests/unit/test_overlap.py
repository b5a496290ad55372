"""The embedded trainer with collection overlapped with the update (``train.overlap``): each rollout after
the first is collected by the policy from before the last update, trains one update old with the decoupled
objective, and a run stays deterministic and resumes exactly."""

import copy

import pytest
import torch

from amprl.algo.overlap import learner_threads, resolve_overlap
from amprl.checkpoint import load_checkpoint, save_checkpoint
from amprl.config import Config
from amprl.env.curriculum import version_time_limit
from amprl.errors import ConfigError
from amprl.train import Trainer
from tests.unit.test_training_wiring import TINY

# explicit, so that the tests overlap on a one-core machine too; fp32 so that log-probs compare tightly
OVERLAP = [*TINY, "train.overlap=true", "train.precision=fp32"]
KEYS = ("policy_loss", "value_loss", "approx_kl", "style_reward", "disc_loss", "episode_length", "policy_lag")


def trainer(tmp_path, *extra) -> Trainer:
    return Trainer(Config.load(overrides=OVERLAP + list(extra)), tmp_path)


def same(a: dict, b: dict) -> bool:
    return all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in KEYS)


def test_each_rollout_after_the_first_trains_one_update_old_and_the_rows_count_it(tmp_path):
    tr = trainer(tmp_path)
    assert tr.overlap and tr.behaviour is not tr.policy
    rows = [tr.train_iteration() for _ in range(4)]
    assert [r["policy_lag"] for r in rows] == [0, 1, 1, 1]
    assert [r["policy_version"][1] for r in rows] == [0, 0, 1, 2]  # the collecting policy's updates
    assert all(r["overlap"] for r in rows) and tr.pending is not None
    assert tr.pending.policy_version == (0, 3)  # collected during the 4th update by the policy before it


def test_lagged_rollouts_train_with_the_decoupled_objective(tmp_path, monkeypatch):
    import amprl.algo.agent as agent

    seen = []
    real = agent.add_proximal_log_probs
    monkeypatch.setattr(agent, "add_proximal_log_probs",
                        lambda p, b, lag, anchor_fresh=False: seen.append(lag.clone()) or real(p, b, lag, anchor_fresh))
    tr = trainer(tmp_path)
    for _ in range(3):
        tr.train_iteration()
    assert len(seen) == 2 and all(bool((lag == 1).all()) for lag in seen)  # iteration 1 (lag 0): standard


def test_the_collector_runs_the_policy_from_before_the_update_not_the_one_being_trained(tmp_path):
    tr = trainer(tmp_path)
    tr.train_iteration()
    before = copy.deepcopy(tr.policy)  # the policy of version (0, 1), which collects during the next update
    tr.train_iteration()
    ro = tr.pending
    T, N = ro.log_probs.shape
    with torch.no_grad():
        old = before.log_prob(ro.obs.reshape(T * N, -1), ro.actions.reshape(T * N, -1)).reshape(T, N)
        new = tr.policy.log_prob(ro.obs.reshape(T * N, -1), ro.actions.reshape(T * N, -1)).reshape(T, N)
    torch.testing.assert_close(ro.log_probs, old, atol=1e-4, rtol=1e-5)
    assert (ro.log_probs - new).abs().max() > 1e-3  # the updated policy would have given other log-probs


def test_overlapped_runs_are_deterministic_whatever_the_threads_timing(tmp_path):
    a, b = trainer(tmp_path / "a"), trainer(tmp_path / "b")
    for _ in range(4):
        assert same(a.train_iteration(), b.train_iteration())


def test_a_checkpoint_keeps_the_rollout_collected_ahead_and_a_resumed_run_continues_exactly(tmp_path):
    whole = trainer(tmp_path / "whole")
    rows = [whole.train_iteration() for _ in range(4)]
    first = trainer(tmp_path / "first")
    for _ in range(2):
        first.train_iteration()
    path = save_checkpoint(first.state_dict(), tmp_path / "ckpt.pt")
    state = load_checkpoint(path)
    assert "pending_rollout" in state  # collected during iteration 2's update, trained by iteration 3
    resumed = trainer(tmp_path / "resumed")
    resumed.load_state_dict(state)
    assert resumed.pending is not None and resumed.pending.policy_version == (0, 1)
    for row in rows[2:]:
        assert same(row, resumed.train_iteration())


def test_a_run_stopped_at_its_budget_keeps_the_rollout_collected_ahead_and_resumes_exactly(tmp_path):
    """The last iteration collects ahead too: the checkpoint holds that rollout, so stopping at max_samples
    and resuming gives the run that never stopped (a run never resumed pays one rollout for it)."""
    from amprl.run_folder import CHECKPOINT
    from amprl.train import new_run, resumed_run

    cfg = Config.load(overrides=OVERLAP + ["train.max_samples=64"])
    with new_run(cfg, tmp_path / "a") as tr:
        rows_a = [tr.train_iteration() for _ in range(2)]
        tr.save()
    assert "pending_rollout" in load_checkpoint(tmp_path / "a" / CHECKPOINT)
    with resumed_run(tmp_path / "a", ["train.max_samples=128"]) as (tr, _):
        rows_a += [tr.train_iteration() for _ in range(2)]
    whole = trainer(tmp_path / "b")
    rows_b = [whole.train_iteration() for _ in range(4)]
    assert all(same(x, y) for x, y in zip(rows_a, rows_b))


def test_each_rollouts_time_limit_is_its_collecting_versions(tmp_path):
    tr = trainer(tmp_path, "env.episode_steps=6", "env.episode_steps_start=3", "env.episode_anneal_samples=64",
                 "env.early_termination=false")
    rows = [tr.train_iteration() for _ in range(4)]
    assert [r["time_limit"] for r in rows] == [version_time_limit(tr.cfg, r["policy_version"][1]) for r in rows]
    assert [r["time_limit"] for r in rows] == [3, 3, 4, 6]
    assert rows[1]["episode_length"] == 3  # truncated at its own version's limit


def test_auto_overlaps_on_two_cores_only_and_never_under_style_termination_or_the_device_loop():
    cfg = Config.load(overrides=["train.overlap=auto"])
    assert resolve_overlap(cfg, False, False, cores=2) == (True, "auto: 2 cores")
    assert resolve_overlap(cfg, False, False, cores=1) == (False, "auto: 1 core available")
    on, why = resolve_overlap(cfg, False, True, cores=8)
    assert not on and "style termination" in why
    assert not resolve_overlap(cfg, True, False, cores=8)[0]
    forced = Config.load(overrides=["train.overlap=true"])
    assert resolve_overlap(forced, False, False, cores=1)[0]  # asked for: it runs (on one core it gains nothing)
    with pytest.raises(ConfigError, match="train.overlap=true cannot run here: style termination"):
        resolve_overlap(forced, False, True, cores=2)
    assert resolve_overlap(Config.load(overrides=["train.overlap=false"]), False, False, cores=8)[0] is False


def test_the_learner_leaves_the_collector_a_core():
    cfg = Config.load(overrides=["train.torch_threads=2"])
    assert learner_threads(cfg, True, cores=2) == 1
    assert learner_threads(cfg, True, cores=8) == 2
    assert learner_threads(cfg, False, cores=2) == 2
    assert learner_threads(Config.load(overrides=["train.torch_threads=1"]), True, cores=1) == 1


def test_overlap_with_style_termination_is_a_one_line_error(tmp_path):
    with pytest.raises(ConfigError, match="style termination"):
        trainer(tmp_path, "amp.style_termination_reward=0.5")
