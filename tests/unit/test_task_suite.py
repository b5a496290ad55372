"""bench/task_suite.py's summary: what the Table 1 comparison is computed from (no training here)."""

import sys

import pytest

from tests.conftest import REPO

sys.path.append(str(REPO / "bench"))  # (after the packages: bench/cluster.py must not hide cluster/)
import task_suite as ts  # noqa: E402


def point(target, ret, near, falls=0.0):
    return {"target": target, "samples": target, "task_return": ret, "fall_rate": falls, "episode_length": 300.0,
            "nearest_pose_m": near, "style_reward": 0.7, "unseen_policy_accuracy": 0.8}


def result(run, seed, curve, budget, still=0.1):
    spec = ts.RUNS[run]
    return {"run": run, "seed": seed, "task": spec.task, "dataset": spec.dataset, "budget": budget,
            "untrained": {"task_return": 0.01, "fall_rate": 1.0, "episode_length": 30.0, "nearest_pose_m": 0.2,
                          "still_task_return": still}, "curve": curve}


def test_points_are_the_targets_every_seed_reached_with_mean_and_spread_and_the_style_ratio():
    M = ts.M
    results = [
        result("heading-locomotion", 0, [point(M, 0.2, 0.06), point(2 * M, 0.5, 0.05)], 2 * M),
        result("heading-locomotion", 1, [point(M, 0.4, 0.08)], 2 * M),  # seed 1 is one point short
        result("style-locomotion", 0, [point(M, 0.0, 0.05), point(2 * M, 0.0, 0.04)], 2 * M),
    ]
    summary = {s["run"]: s for s in ts.summarise(results)}
    heading = summary["heading-locomotion"]
    assert [p["target"] for p in heading["points"]] == [M]  # only where both seeds are
    p = heading["points"][0]
    assert p["task_return"]["mean"] == pytest.approx(0.3) and p["task_return"]["std"] == pytest.approx(0.1)
    assert p["style_ratio"] == pytest.approx(0.07 / 0.05)  # same dataset, same samples
    assert "style_ratio" not in summary["style-locomotion"]["points"][0]
    md = ts.table(list(summary.values()))
    assert "0.300 ± 0.100" in md and "| 1.40 |" in md
    assert "0.60 at 10M" in md  # the goal is judged at the run's own budget, not at a shorter --samples one


def test_the_goal_is_met_or_missed_by_how_much_at_the_budget():
    M = ts.M
    met = ts.table(ts.summarise([result("location-locomotion", 0, [point(5 * M, 0.36, 0.1)], 5 * M)]))
    missed = ts.table(ts.summarise([result("location-locomotion", 0, [point(5 * M, 0.20, 0.1)], 5 * M)]))
    assert "| met |" in met and "missed (0.35)" in missed
    # a return above the goal that a character at rest also gets is not the task learned (heading, v* = 1 m/s)
    rest = ts.table(ts.summarise([result("heading-zombie", 0, [point(5 * M, 0.779, 0.06)], 5 * M, still=0.779)]))
    assert "≥ 0.50, but no more than at rest" in rest and "| 0.779 |" in rest


def test_every_dataset_of_the_suite_is_in_the_fixtures():
    for name, spec in ts.RUNS.items():
        assert len(ts.clip_args(spec.dataset)) == 2 * len(ts.DATASETS[spec.dataset]), name
