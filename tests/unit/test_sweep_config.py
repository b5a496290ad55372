"""Sweep files: the grid's trials and their overrides, and one-line errors naming the culprit."""

import pytest

from amprl.errors import AmprlError
from amprl.sweep import SweepConfig, best_row, load_sweep


def test_the_grid_is_every_combination_and_repeats_shift_the_seed():
    s = SweepConfig(grid={"amp.learning_rate": [1e-5, 1e-4], "motion.clips": [["builtin:walk"], ["deepmimic:walk"]]},
                    base={"train.seed": 7, "env.num_envs": 8}, repeats=2)
    assert len(s.points()) == 4
    sets = s.overrides(s.points()[3], repeat=1)
    assert "train.seed=8" in sets and 'motion.clips=["deepmimic:walk"]' in sets and "env.num_envs=8" in sets
    assert s.direction == "min" and SweepConfig(metric="style_reward").direction == "max"


@pytest.mark.parametrize("text,culprit", [
    ("samples: -5\n", "samples"), ("samlpes: 5\n", "samlpes"), ("grid:\n  amp.nope: [1]\n", "amp.nope"),
    ("grid:\n  amp.learning_rate: []\n", "grid"), ("- 1\n", "mapping"), ("metric: speed\n", "metric"),
    ("name: [unclosed\n", "YAML")])
def test_a_bad_sweep_file_is_one_line_naming_the_problem(tmp_path, text, culprit):
    f = tmp_path / "s.yaml"
    f.write_text(text)
    with pytest.raises(AmprlError) as e:
        load_sweep(f)
    msg = str(e.value)
    assert culprit in msg and str(f) in msg and "\n" not in msg


def test_the_best_row_ignores_failed_and_unfinished_trials():
    rows = [{"trial": "a", "pose_error_m": 0.2, "error": None}, {"trial": "b", "pose_error_m": 0.1, "error": "boom"},
            {"trial": "c", "pose_error_m": None, "error": None}, {"trial": "d", "pose_error_m": 0.15, "error": None}]
    assert best_row(rows, "pose_error_m", "min")["trial"] == "d"
    assert best_row(rows, "pose_error_m", "max")["trial"] == "a"
    assert best_row([], "pose_error_m", "min") is None


def test_a_trial_overlaps_collection_only_when_its_ray_budget_holds_two_cores():
    one = SweepConfig(grid={"amp.learning_rate": [1e-5]})
    assert "train.overlap=false" in one.overrides(one.points()[0], repeat=0)
    two = SweepConfig(grid={"amp.learning_rate": [1e-5]}, cpus_per_trial=2)
    assert 'train.overlap="auto"' in two.overrides(two.points()[0], repeat=0)
    asked = SweepConfig(grid={"amp.learning_rate": [1e-5]}, base={"train.overlap": True})
    assert "train.overlap=true" in asked.overrides(asked.points()[0], repeat=0)  # the sweep file's own value wins
