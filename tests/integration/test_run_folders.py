"""Run folders a user can trust: what resume may change (and that it is applied), metrics and
TensorBoard consistent with the checkpoint after kill -9, --overwrite, the run lock, plot on a
crashed run. Real `amprl train` subprocesses."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amprl.config import Config
from amprl.run_folder import parse_metrics, read_history, reconcile_metrics
from tests.conftest import REPO
from tests.integration.test_train_cli import SMALL

CMD = [sys.executable, "-m", "amprl.cli.main"]


def amprl(*args, check=True, timeout=300):
    r = subprocess.run([*CMD, *map(str, args)], cwd=REPO, capture_output=True, text=True, timeout=timeout)
    if check and r.returncode != 0:
        raise AssertionError(f"amprl {' '.join(map(str, args))} exited {r.returncode}:\n{r.stderr}")
    return r


def metrics(run: Path) -> list[dict]:
    rows, torn = parse_metrics(run / "metrics.jsonl")
    assert not torn
    return rows


def counters(run: Path) -> dict:
    return torch.load(run / "checkpoint.pt", weights_only=True)["counters"]


def tb_steps(run: Path, tag: str = "iteration") -> list[int]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run / "tb"), size_guidance={"scalars": 0})
    acc.Reload()
    return [e.step for e in acc.Scalars(tag)]


def test_resume_applies_changed_learning_rates_std_and_d_updates_and_records_them(tmp_path):
    run = tmp_path / "run"
    amprl("train", "--out", run, "--max-samples", "512", *SMALL)
    disc_before = torch.load(run / "checkpoint.pt", weights_only=True)["disc"]
    r = amprl("train", "--resume", run, "--max-samples", "768", "--set", "amp.learning_rate=3e-3",
              "--set", "ppo.policy_lr=2e-3", "--set", "ppo.value_lr=1e-3", "--set", "ppo.log_std=-2.0",
              "--set", "amp.updates_per_iteration=0", "--set", "amp.grad_penalty=5")
    assert "changed amp.learning_rate: 2.5e-06 → 0.003" in r.stdout
    s = torch.load(run / "checkpoint.pt", weights_only=True)
    assert s["counters"]["samples"] == 768  # the new max_samples
    assert s["disc_opt"]["param_groups"][0]["lr"] == pytest.approx(3e-3)  # not the restored 2.5e-6
    assert s["policy_opt"]["param_groups"][0]["lr"] == pytest.approx(2e-3)
    assert s["value_opt"]["param_groups"][0]["lr"] == pytest.approx(1e-3)
    assert torch.allclose(s["policy"]["log_std"], torch.full_like(s["policy"]["log_std"], -2.0))
    for k, v in disc_before.items():  # 0 D updates per iteration: D did not move
        assert torch.equal(s["disc"][k], v), k
    assert "learning_rate: 0.003" in (run / "config.yaml").read_text()
    hist = read_history(run)
    assert [h["event"] for h in hist] == ["start", "resume"]
    assert hist[1]["samples"] == 512 and hist[1]["incarnation"] == 1
    assert hist[1]["changes"]["amp.learning_rate"] == {"old": 2.5e-6, "new": 3e-3}
    assert hist[1]["changes"]["amp.grad_penalty"] == {"old": Config().amp.grad_penalty, "new": 5.0}
    assert [m["iteration"] for m in metrics(run)] == [1, 2, 3]


def test_reconcile_moves_rows_past_the_checkpoint_and_drops_a_torn_line(tmp_path):
    rows = [{"iteration": i, "samples": 256 * i} for i in range(1, 6)]
    text = "".join(json.dumps(r) + "\n" for r in rows) + '{"iteration": 6, "sam'
    (tmp_path / "metrics.jsonl").write_text(text)
    assert parse_metrics(tmp_path / "metrics.jsonl") == (rows, True)
    assert reconcile_metrics(tmp_path, 3) == 2
    assert metrics(tmp_path) == rows[:3]
    moved = [json.loads(x) for x in (tmp_path / "metrics.superseded.jsonl").read_text().splitlines()]
    assert [m["iteration"] for m in moved] == [4, 5] and all(m["superseded_at_iteration"] == 3 for m in moved)
    assert reconcile_metrics(tmp_path, 3) == 0  # idempotent


def test_a_bad_line_in_the_middle_of_the_metrics_is_an_error_naming_it(tmp_path):
    from amprl.errors import AmprlError

    (tmp_path / "metrics.jsonl").write_text('{"iteration": 1}\nnot json\n{"iteration": 2}\n')
    with pytest.raises(AmprlError, match="line 2"):
        parse_metrics(tmp_path / "metrics.jsonl")


def test_plot_works_on_a_crashed_run_with_a_torn_last_line(tmp_path):
    run = tmp_path / "run"
    amprl("train", "--out", run, "--max-samples", "512", *SMALL)
    with open(run / "metrics.jsonl", "a") as f:
        f.write('{"iteration": 3, "samp')
    r = amprl("plot", run, "-o", tmp_path / "c.png")
    assert f"wrote {tmp_path / 'c.png'}" in r.stdout and (tmp_path / "c.png").stat().st_size > 10_000


def test_overwrite_starts_a_started_run_clean_and_other_files_stay(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("old: run\n")
    (run / "metrics.jsonl").write_text('{"iteration": 1, "samples": 1}\n' * 3)
    (run / "notes.txt").write_text("mine")
    r = amprl("train", "--out", run, "--max-samples", "256", *SMALL, check=False)
    assert r.returncode == 2 and "--overwrite" in r.stderr
    amprl("train", "--out", run, "--max-samples", "256", "--overwrite", *SMALL)
    assert [m["iteration"] for m in metrics(run)] == [1]
    assert (run / "notes.txt").read_text() == "mine"
    assert read_history(run)[0]["overwrite"] is True


def test_a_second_trainer_on_a_folder_in_use_gets_a_clear_error(tmp_path):
    run = tmp_path / "run"
    p = subprocess.Popen([*CMD, "train", "--out", str(run), "--max-samples", "10000000", *SMALL], cwd=REPO,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not (run / "checkpoint.pt").exists():
            time.sleep(0.2)
        for args in (["--resume", run], ["--out", run, "--overwrite", *SMALL]):
            r = amprl("train", *args, check=False)
            assert r.returncode == 2 and "is in use by amprl pid" in r.stderr and str(p.pid) in r.stderr, r.stderr
        assert p.poll() is None  # the first one is unharmed
    finally:
        p.send_signal(signal.SIGINT)
        p.wait(timeout=120)
    assert p.returncode == 0
    assert not (run / "run.lock").exists()  # released on a clean stop
    rows = metrics(run)
    assert [m["iteration"] for m in rows] == list(range(1, len(rows) + 1))


def _kill_then_resume(root: Path, delay: float) -> None:
    run = root / "run"
    p = subprocess.Popen([*CMD, "train", "--out", str(run), "--max-samples", "10000000", *SMALL], cwd=REPO,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not (run / "metrics.jsonl").exists():
        time.sleep(0.05)
    time.sleep(delay)
    p.kill()  # SIGKILL: no handler runs
    p.wait()
    if not (run / "checkpoint.pt").exists():  # killed before the first checkpoint
        r = amprl("train", "--resume", run, check=False)
        assert r.returncode == 2 and "no checkpoint" in r.stderr
        amprl("train", "--out", run, "--overwrite", "--max-samples", "512", *SMALL)
    else:
        start = counters(run)["samples"]
        amprl("train", "--resume", run, "--max-samples", str(start + 512))
    rows = metrics(run)
    c = counters(run)
    assert [m["iteration"] for m in rows] == list(range(1, c["iteration"] + 1))  # each iteration once
    assert rows[-1]["samples"] == c["samples"]
    assert tb_steps(run) == [m["samples"] for m in rows]  # TensorBoard: the same, once each


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture], derandomize=True)
@given(delay=st.floats(0.0, 4.0))
def test_after_kill_9_at_any_moment_resume_leaves_each_iteration_once(tmp_path_factory, delay):
    _kill_then_resume(tmp_path_factory.mktemp("kill"), delay)
