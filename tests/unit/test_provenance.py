"""Where a run's pieces ran: the history's ``host`` record at every start and resume (precision, CPU, packages),
its summary per run folder, and the learning comparison's note of where each seed ran."""

import json
import sys

import mujoco
import torch

from amprl.provenance import run_hosts
from amprl.run_folder import read_history
from tests.conftest import REPO
from tests.unit.test_precision import fp32_then_bf16

sys.path.append(str(REPO / "bench"))  # (after the packages: bench/cluster.py must not hide cluster/)
from compare import compare  # noqa: E402


def test_each_start_and_resume_records_the_precision_cpu_and_packages_it_ran_with(tmp_path):
    run = tmp_path / "run"
    fp32_then_bf16(run)
    start, resume = read_history(run)
    assert start["host"]["precision"] == "fp32" and resume["host"]["precision"] == "bf16"
    assert start["host"]["cpu"] == torch.backends.cpu.get_cpu_capability()
    assert start["host"]["torch"] == torch.__version__ and start["host"]["mujoco"] == mujoco.__version__
    hosts = run_hosts(run)
    assert hosts["precision"] == "fp32+bf16"  # (both pieces, in the order they ran)
    assert hosts["cpu"] == torch.backends.cpu.get_cpu_capability()  # (one machine: not repeated)


def test_a_history_from_before_the_record_summarises_to_nothing(tmp_path):
    (tmp_path / "history.jsonl").write_text(json.dumps({"event": "start", "samples": 0}) + "\n")
    assert run_hosts(tmp_path) == {}


def _curve(folder, name, host=None):
    folder.mkdir(exist_ok=True)
    point = {"target": 1000, "samples": 1024, "pose_error_m": 0.1, **({"host": host} if host else {})}
    (folder / f"{name}.curve.json").write_text(json.dumps([point]))


def test_the_comparison_says_where_each_seed_ran_and_which_seeds_predate_the_record(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    _curve(a, "walk-seed0")
    _curve(a, "walk-seed1", {"precision": "fp32", "cpu": "AVX2"})
    _curve(b, "walk-seed0", {"precision": "bf16", "cpu": "AVX512"})
    _curve(b, "walk-seed1", {"precision": "bf16", "cpu": "AVX512"})
    table = compare(a, b, ("a", "b"), ["pose_error_m"])
    assert "- a, walk: seed 1 fp32 (AVX2); the other seeds ran before hosts were recorded" in table
    assert "- b, walk: seed 0 bf16 (AVX512), seed 1 bf16 (AVX512)" in table
    _curve(b, "walk-seed0")
    _curve(b, "walk-seed1")
    table = compare(a, b, ("a", "b"), ["pose_error_m"])
    assert "Where the seeds ran" in table
    assert "- b, walk: every seed ran before hosts were recorded" in table
    _curve(a, "walk-seed1")
    assert "Where the seeds ran" not in compare(a, b, ("a", "b"), ["pose_error_m"])
