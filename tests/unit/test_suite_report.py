"""bench/suite_report.py: the learning suite's mean ± spread over seeds, the table the results page quotes (no
training here)."""

import sys

import numpy as np

from tests.conftest import REPO

sys.path.append(str(REPO / "bench"))  # (after the packages: bench/cluster.py must not hide cluster/)
import suite_report  # noqa: E402


def run(clip, seed, errors, untrained=0.2, unseen=None):
    curve = [{"target": t, "samples": t + 5, "pose_error_m": e, "fall_rate": 0.0, "episode_length": 600.0,
              **({"unseen_policy_accuracy": unseen} if unseen is not None else {})} for t, e in errors]
    return {"clip": clip, "seed": seed, "curve": curve,
            "untrained": {"pose_error_m": untrained, "fall_rate": 1.0, "episode_length": 40.0}}


def test_over_seeds_keeps_only_the_points_every_seed_reached_with_their_mean_and_spread():
    results = [run("walk", 0, [(1, 0.10), (2, 0.06)], untrained=0.17), run("walk", 1, [(1, 0.14)], untrained=0.15),
               run("spinkick", 0, [(1, 0.30)], unseen=0.9)]
    walk, spin = suite_report.over_seeds(results)
    assert walk["clip"] == "walk" and walk["seeds"] == [0, 1]
    assert [p["target"] for p in walk["points"]] == [1]  # seed 1 never reached 2: no mean over one seed at 2
    err = walk["points"][0]["pose_error_m"]
    assert np.isclose(err["mean"], 0.12) and np.isclose(err["std"], 0.02) and err["n"] == 2
    assert np.isclose(walk["untrained"]["pose_error_m"], 0.16)
    assert "unseen_policy_accuracy" not in walk["points"][0]  # (rows from before it was logged lack it)
    assert spin["points"][0]["unseen_policy_accuracy"] == {"mean": 0.9, "std": 0.0, "n": 1}


def test_the_seed_table_prints_mean_plus_minus_spread_and_a_dash_for_what_was_not_measured():
    md = suite_report.seed_table(suite_report.over_seeds([run("walk", 0, [(1_000_000, 0.10)]),
                                                          run("walk", 1, [(1_000_000, 0.14)])]))
    row = md.splitlines()[2]
    assert row.startswith("| walk | 2 | 1M | 0.120 ± 0.020 | — | 0.200 | 0.00 ± 0.00 | 600 ± 0 | — |"), row
