"""bench/long_runs.py (the long runs' queue) and the suite's resume rule it relies on: what counts as done is
what the committed curves hold, so a fresh machine redoes only what is missing."""

from __future__ import annotations

import json
import sys

import pytest

from tests.conftest import REPO

sys.path.append(str(REPO / "bench"))  # (after the packages: bench/cluster.py must not hide cluster/)
import learning_suite  # noqa: E402
import long_runs as bench_queue  # noqa: E402
import run_claims  # noqa: E402


def _curve(path, targets):
    path.write_text(json.dumps([{"target": t, "samples": t + 7, "pose_error_m": 0.1} for t in targets]))


def test_progress_counts_the_curve_points_each_queued_suite_holds(tmp_path):
    entry = {"name": "x", "args": ["--samples", "3000000", "--points", "3", "--clips", "walk", "spinkick",
                                   "--seeds", "0", "1", "--out", str(tmp_path)]}
    assert bench_queue.progress(entry) == (0, 12)
    _curve(tmp_path / "walk-seed0.curve.json", [1_000_000, 2_000_000, 3_000_000])
    _curve(tmp_path / "spinkick-seed1.curve.json", [1_000_000, 2_500_000])  # (another budget's point: not counted)
    assert bench_queue.progress(entry) == (4, 12)


def test_a_queue_entry_without_an_out_folder_is_refused(tmp_path):
    q = tmp_path / "q.yaml"
    q.write_text("cores:\n  0:\n    - name: lost\n      args: [--samples, '10', --clips, walk]\n")
    with pytest.raises(bench_queue.QueueError, match="lost"):
        bench_queue.load_queue(q)


def test_a_queue_file_broken_while_a_runner_works_is_said_once_and_the_last_good_queue_kept(tmp_path, capsys):
    q = tmp_path / "q.yaml"
    q.write_text("cores:\n  0:\n    - name: a\n      args: [--clips, walk, --out, x]\n")
    good = bench_queue.reread_queue(q, None)
    assert [e["name"] for e in good["0"]] == ["a"]
    q.write_text("cores:\n  0:\n    - name: b (moved: to core 1)\n      args: [--out, y]\n")  # (an unquoted ': ')
    assert bench_queue.reread_queue(q, good) is good
    said = capsys.readouterr().out
    assert said.count("\n") == 1 and "cannot read the queue" in said and str(q) in said
    with pytest.raises(bench_queue.QueueError, match="cannot read the queue"):
        bench_queue.reread_queue(q, None)  # (a runner with no queue yet has nothing to go on with)
    q.write_text("- just a list\n")
    with pytest.raises(bench_queue.QueueError, match="'cores' mapping"):
        bench_queue.load_queue(q)
    q.write_text("cores:\n  0:\n    - name: a\n      rate: fast\n      args: [--out, x]\n")
    with pytest.raises(bench_queue.QueueError, match="'a': rate must be a positive number"):
        bench_queue.load_queue(q)
    q.write_text("cores:\n  first:\n    - name: a\n      args: [--out, x]\n")
    with pytest.raises(bench_queue.QueueError, match="'first' under 'cores' is not a core number"):
        bench_queue.load_queue(q)


def test_the_committed_queue_loads_and_names_an_out_folder_per_entry():
    queue = bench_queue.load_queue()
    assert set(queue) == {"0", "1", "0,1"} and all(e["name"] for es in queue.values() for e in es)
    assert bench_queue.cores_of("0,1") == [0, 1]
    with pytest.raises(bench_queue.QueueError, match="distinct cores"):
        bench_queue.cores_of("1,1")


def test_a_suite_another_live_runner_claims_is_skipped_and_a_dead_runners_claim_is_not(tmp_path, monkeypatch):
    import os
    import subprocess

    monkeypatch.setenv("AMPRL_RUNS", str(tmp_path / "runs"))
    out = str(tmp_path / "o")
    entry = {"name": "walk, 3 seeds", "args": ["--samples", "10", "--clips", "walk", "--seeds", "0", "1", "2",
                                              "--out", out]}
    seed2 = {"name": "walk, seed 2", "args": ["--samples", "10", "--clips", "walk", "--seeds", "2", "--out", out]}
    other_seeds = {"name": "walk, seeds 3 and 4", "args": ["--samples", "10", "--clips", "walk", "--seeds", "3", "4",
                                                          "--out", out]}
    assert bench_queue.claimed_elsewhere(entry, os.getpid()) is None  # no claim
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        for f in bench_queue.claim_files(entry):
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_text(json.dumps({"pid": other.pid}))
        assert bench_queue.claimed_elsewhere(entry, os.getpid()) == other.pid
        assert bench_queue.claimed_elsewhere(seed2, os.getpid()) == other.pid  # it shares a run: skipped
        assert bench_queue.claimed_elsewhere(other_seeds, os.getpid()) is None  # same --out, other runs: free
        assert bench_queue.claimed_elsewhere(entry, other.pid) is None  # its own claim
        run_claims.release(bench_queue.claim_files(entry))  # another runner's claims are not removed
        assert all(f.exists() for f in bench_queue.claim_files(entry))
    finally:
        other.kill()
        other.wait()
    assert bench_queue.claimed_elsewhere(entry, os.getpid()) is None  # the claimant is gone
    mine = run_claims.claim(bench_queue.claim_files(seed2), core="1")
    assert bench_queue.claimed_elsewhere(seed2, os.getpid()) is None and bench_queue.claimed_elsewhere(seed2, 1) == os.getpid()
    run_claims.release(mine)
    assert not any(f.exists() for f in mine)


def test_a_complete_curve_is_not_retrained_when_its_run_folder_is_gone(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(learning_suite, "cli", lambda *a, **k: calls.append(a))
    monkeypatch.setattr(learning_suite, "evaluate", lambda *a, **k: calls.append(a) or {})
    curve = tmp_path / "walk-seed0.curve.json"
    _curve(curve, [1_000_000, 2_000_000])
    got = learning_suite.train_in_pieces(tmp_path / "gone", [1_000_000, 2_000_000], [], 32, None, tmp_path / "log",
                                         curve)
    assert calls == [] and [p["target"] for p in got] == [1_000_000, 2_000_000]
    # one point missing and no run folder: the run starts again from nothing (the first piece's arguments)
    learning_suite.train_in_pieces(tmp_path / "gone", [1_000_000, 2_000_000, 3_000_000], ["--motion", "w"], 32,
                                   None, tmp_path / "log", curve)
    trains = [c[0] for c in calls if isinstance(c[0], list) and c[0][0] == "train"]
    assert len(trains) == 3 and trains[0][:3] == ["train", "--motion", "w"] and "--overwrite" in trains[0]


def _entry(name, out, samples, seeds, runs):
    return {"name": name, "args": ["--samples", str(samples), "--points", "2", "--clips", "walk", "--seeds",
                                   *map(str, seeds), "--out", str(out), "--runs", str(runs)]}


def test_with_a_deadline_a_suite_that_would_not_finish_is_left_and_the_next_that_fits_runs(tmp_path, monkeypatch,
                                                                                            capsys):
    import datetime as dt

    runs, out = tmp_path / "runs", tmp_path / "out"
    trained = {"walk-seed1": 1_500_000}  # (a run folder this machine still holds: half of it is done)
    monkeypatch.setattr(learning_suite, "samples_of", lambda run: trained.get(run.name, 0))
    out.mkdir()
    _curve(out / "walk-seed2.curve.json", [1_000_000, 2_000_000])  # (complete: nothing left to train)
    big = _entry("big", out, 2_000_000, [0, 1, 2], runs)
    small = _entry("small", out, 500_000, [3], runs)
    assert bench_queue.samples_to_train(big) == 2_000_000 + 500_000 + 0
    assert bench_queue.samples_to_train(small) == 500_000
    now = dt.datetime(2026, 12, 24, 12, 0)
    deadline = now + dt.timedelta(minutes=45)  # 2,700 s: at 1,000 samples/s × 1.15, 2.5M needs 48 min, 0.5M 10
    assert not bench_queue.fits(big, deadline, 1000.0, now=now)[0]
    ok, why = bench_queue.fits(small, deadline, 1000.0, now=now)
    assert ok and "~10 min" in why
    assert bench_queue.fits(big, deadline, 1000.0, margin=1.0, now=now)[0]  # (2,500 s of the 2,700 left)
    assert bench_queue.fits(big, None, 1000.0)[0] and bench_queue.fits(big, deadline, None)[0]  # (no reckoning)
    assert bench_queue.fits({**big, "rate": 2000}, deadline, 1000.0, now=now)[0]  # (the entry's own rate first)
    far = dt.datetime.now() + dt.timedelta(minutes=45)
    said = set()
    assert bench_queue.next_suite([big, small], far, 1000.0, bench_queue.FIT_MARGIN, said) is small
    assert bench_queue.next_suite([big, small], far, 1000.0, bench_queue.FIT_MARGIN, said) is small
    log = capsys.readouterr().out
    assert log.count("big: left for later") == 1 and "min left" in log  # (said once, not at every look)
    assert bench_queue.next_suite([big], far, 100.0, bench_queue.FIT_MARGIN, said) is None


def test_a_rate_measured_on_the_humanoid_is_not_applied_to_the_dog(tmp_path, monkeypatch, capsys):
    """A runner that measured 2,142 samples/s on a walk suite reckons a 5M dog suite at the dog's own rate (here
    --rate 1,250 × 1.15: 77 min, left) and another walk suite at the measured one (no margin)."""
    import datetime as dt

    runs, out = tmp_path / "runs", tmp_path / "out"
    monkeypatch.setattr(learning_suite, "samples_of", lambda run: 0)
    dog = {"name": "dog", "args": ["--samples", "5000000", "--points", "5", "--clips", "pace", "--seeds", "0",
                                   "--out", str(out), "--runs", str(runs)]}
    walk = _entry("walk", out, 5_000_000, [1], runs)
    assert bench_queue.kind(dog) == "dog" and bench_queue.kind(walk) == "humanoid"
    in_48_min = dt.datetime.now() + dt.timedelta(minutes=48)  # the walk needs 39 min at 2,142/s, the dog 77 at 1,250
    said = set()
    got = bench_queue.next_suite([dog, walk], in_48_min, 1250.0, bench_queue.FIT_MARGIN, said, {"humanoid": 2142.0})
    assert got is walk and "dog: left for later (needs ~77 min at 1250 samples/s" in capsys.readouterr().out
    assert bench_queue.next_suite([dog], in_48_min, 1250.0, bench_queue.FIT_MARGIN, said, {"dog": 1800.0}) is dog


def test_a_deadline_is_a_time_to_come_in_a_form_given(monkeypatch):
    import datetime as dt

    now = dt.datetime(2026, 12, 24, 12, 0)
    assert bench_queue.parse_deadline("13:40", now) == dt.datetime(2026, 12, 24, 13, 40)
    assert bench_queue.parse_deadline("2026-12-25T01:00", now) == dt.datetime(2026, 12, 25, 1, 0)
    with pytest.raises(bench_queue.QueueError, match="has passed"):
        bench_queue.parse_deadline("11:59", now)
    with pytest.raises(bench_queue.QueueError, match="HH:MM"):
        bench_queue.parse_deadline("soon", now)


def _suite(folder, values_by_seed, target=3_000_000):
    folder.mkdir()
    for seed, v in values_by_seed.items():
        (folder / f"walk-seed{seed}.curve.json").write_text(json.dumps([{"target": target, "pose_error_m": v}]))
    return folder


def test_compare_calls_a_difference_only_beyond_the_larger_seed_range(tmp_path):
    import compare

    a = _suite(tmp_path / "a", {0: 0.060, 1: 0.065, 2: 0.070})
    far = _suite(tmp_path / "far", {0: 0.100, 1: 0.110, 2: 0.105})
    near = _suite(tmp_path / "near", {0: 0.050, 1: 0.090, 2: 0.070})  # range 0.04 > the 0.005 gap
    one = _suite(tmp_path / "one", {0: 0.2})
    row = lambda x, y: compare.compare(x, y, ("x", "y"), ["pose_error_m"]).splitlines()[-1]  # noqa: E731
    assert "called (0.04 > 0.01)" in row(a, far) and "-0.040" in row(a, far)
    assert "inside the spread" in row(a, near)
    assert row(a, one).endswith("| 1 seed |")


def test_compare_summary_is_one_row_per_suite_called_against_the_first(tmp_path):
    import compare

    a = _suite(tmp_path / "a", {0: 0.060, 1: 0.065, 2: 0.070})
    far = _suite(tmp_path / "far", {0: 0.100, 1: 0.110, 2: 0.105})
    near = _suite(tmp_path / "near", {0: 0.050, 1: 0.090, 2: 0.070})
    later = _suite(tmp_path / "later", {0: 0.01}, target=1_000_000)  # no point at 3M
    table = compare.summary([a, far, near, later], ["a", "far", "near", "later"], "walk", 3_000_000, ["pose_error_m"])
    rows = {line.split(" | ")[0].lstrip("| "): line for line in table.splitlines() if line.startswith("| ")}
    assert rows["a"] == "| a | 0, 1, 2 | 0.065 ± 0.004 (3) | not recorded ×3 |"
    assert "0.105 ± 0.004 (3); called |" in rows["far"]
    assert "; inside the spread |" in rows["near"]
    assert "none at 3M" in rows["later"]


def test_compare_side_by_side_keeps_to_the_clip_asked_for(tmp_path):
    import compare

    a = _suite(tmp_path / "a", {0: 0.060, 1: 0.065})
    b = _suite(tmp_path / "b", {0: 0.100, 1: 0.110})
    for folder in (a, b):
        (folder / "spinkick-seed0.curve.json").write_text(json.dumps([{"target": 3_000_000, "pose_error_m": 0.3}]))
    clips = lambda table: {line.split(" | ")[0].lstrip("| ") for line in table.splitlines()[2:] if line.startswith("| ")}  # noqa: E731
    assert clips(compare.compare(a, b, ("a", "b"), ["pose_error_m"])) == {"spinkick", "walk"}
    assert clips(compare.compare(a, b, ("a", "b"), ["pose_error_m"], clip="walk")) == {"walk"}


def test_a_suite_keeps_each_runs_untrained_evaluation_beside_its_curve(tmp_path, monkeypatch):
    """Suites sharing an --out rewrite its suite.json: the untrained policy's numbers must live per run."""
    import amprl.cli.motions

    ev = {"pose_error_m": 0.184, "fall_rate": 1.0}
    monkeypatch.setattr(learning_suite, "untrained", lambda *a, **k: tmp_path / "base")
    monkeypatch.setattr(learning_suite, "evaluate", lambda run, *a, **k: dict(ev) if run.name == "base" else {})
    monkeypatch.setattr(learning_suite, "train_in_pieces", lambda *a, **k: [{"target": 10, "samples": 10}])
    monkeypatch.setattr(learning_suite, "training_rows", lambda *a, **k: [])
    monkeypatch.setattr(amprl.cli.motions, "inspect_report", lambda *a, **k: {"joint_limit_violations_deg": {}})
    out = tmp_path / "out"
    out.mkdir()
    a = learning_suite.build_parser().parse_args(["--samples", "10", "--clips", "walk", "--seeds", "2",
                                                  "--out", str(out), "--runs", str(tmp_path / "runs")])
    got = learning_suite._suite_clip("walk", 2, a, (0,))
    assert got["untrained"] == ev
    assert json.loads((out / "walk-seed2.untrained.json").read_text()) == ev


FAKE_SUITE = """
import json, sys, time
from pathlib import Path
a = sys.argv[1:]
samples, points, out = int(a[a.index("--samples") + 1]), int(a[a.index("--points") + 1]), Path(a[a.index("--out") + 1])
Path(out, "started").write_text("")
while not Path(out, "go").exists():
    time.sleep(0.05)
targets = [int(round(samples * (k + 1) / points)) for k in range(points)]
Path(out, "walk-seed0.curve.json").write_text(json.dumps([{"target": t, "samples": t, "pose_error_m": 0.1} for t in targets]))
"""


def test_a_drained_runner_finishes_the_suite_under_way_and_starts_no_other(tmp_path):
    """`stop --drain` (SIGUSR1): the suite running when it comes completes (its curve written), the next queued one
    is never started, and the log says so."""
    import os
    import signal
    import subprocess
    import time

    code = tmp_path / "code"
    (code / "bench").mkdir(parents=True)
    (code / "bench" / "learning_suite.py").write_text(FAKE_SUITE)
    first, second = tmp_path / "first", tmp_path / "second"
    for d in (first, second):
        d.mkdir()
    entry = "  - name: {}\n    args: [--samples, '1000', --points, '2', --clips, walk, --seeds, '0', --out, {}]\n"
    queue = tmp_path / "queue.yaml"
    queue.write_text("cores:\n  0:\n" + entry.format("first", first) + entry.format("second", second))
    log = tmp_path / "log"
    env = {**os.environ, "AMPRL_RUNS": str(tmp_path / "runs")}
    with open(log, "w") as f:
        p = subprocess.Popen([sys.executable, str(REPO / "bench" / "long_runs.py"), "_run", "--core", "0", "--code",
                              str(code), "--queue", str(queue)], stdout=f, stderr=subprocess.STDOUT, env=env)
    try:
        for _ in range(600):
            if (first / "started").exists():
                break
            time.sleep(0.05)
        assert (first / "started").exists(), log.read_text()
        p.send_signal(signal.SIGUSR1)
        time.sleep(0.5)
        (first / "go").write_text("")
        assert p.wait(timeout=60) == 0
    finally:
        p.kill()
    text = log.read_text()
    assert (first / "walk-seed0.curve.json").exists() and "first: exit 0, 2/2 points" in text
    assert not (second / "started").exists() and "drained" in text


def test_a_run_on_a_group_of_cores_trains_with_as_many_threads_and_without_the_overlap(tmp_path, monkeypatch):
    """--threads 2: the first piece says train.torch_threads=2 and train.overlap=false (the one-core runs'
    algorithm: no one-update-old samples) before the suite's own --set, which may still override it; one core says
    torch_threads=1 and leaves the overlap alone."""
    calls = []
    monkeypatch.setattr(learning_suite, "cli", lambda args, core, log: calls.append((args, core)))
    monkeypatch.setattr(learning_suite, "evaluate", lambda *a, **k: {})
    for core in [(0, 1), (1,)]:
        learning_suite.train_in_pieces(tmp_path / f"run{core}", [10], ["--set", "x=1"], 32, core, tmp_path / "log",
                                       tmp_path / f"c{core}.json")
    (group, on_group), (single, on_one) = calls
    assert on_group == (0, 1) and on_one == (1,)
    assert group.index("train.overlap=false") < group.index("x=1") and "train.torch_threads=2" in group
    assert "train.torch_threads=1" in single and not any("overlap" in x for x in single)
    assert learning_suite.cpu_set((0, 1)) == {0, 1} and learning_suite.cpu_set((1,)) == {1}
    assert learning_suite.cpu_set(None) is None


def test_a_suite_refuses_more_threads_per_run_than_it_has_cores(tmp_path, capsys):
    import subprocess

    import os

    cores = sorted(os.sched_getaffinity(0))
    r = subprocess.run([sys.executable, str(REPO / "bench" / "learning_suite.py"), "--threads", str(len(cores) + 1),
                        "--cores", *map(str, cores), "--out", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 2 and f"--threads {len(cores) + 1}: a run needs that many of the cores {cores}" in r.stderr


def test_a_group_runner_gives_its_suites_both_cores_and_no_runner_starts_on_a_core_it_holds(tmp_path):
    """A queue keyed "0,1" runs each suite with --cores 0 1 --threads 2; while it runs, `start` of core 1's queue
    or of the group again is refused in one line naming the runner, and `stop --core 1` stops it."""
    import os
    import subprocess
    import time

    code = tmp_path / "code"
    (code / "bench").mkdir(parents=True)
    (code / "bench" / "learning_suite.py").write_text(FAKE_SUITE)
    out = tmp_path / "out"
    out.mkdir()
    queue = tmp_path / "queue.yaml"
    entry = f"  - name: both\n    args: [--samples, '1000', --points, '1', --clips, walk, --seeds, '0', --out, {out}]\n"
    queue.write_text("cores:\n  1:\n" + entry.replace("both", "one") + '  "0,1":\n' + entry)
    runs = tmp_path / "runs"
    runs.mkdir()
    env = {**os.environ, "AMPRL_RUNS": str(runs), "AMPRL_STATE": str(tmp_path / "state")}
    script = str(REPO / "bench" / "long_runs.py")
    with open(tmp_path / "log", "w") as f:
        p = subprocess.Popen([sys.executable, script, "_run", "--core", "0,1", "--code", str(code), "--queue",
                              str(queue)], stdout=f, stderr=subprocess.STDOUT, env=env)
    try:
        (runs / "long_runs.pids.json").write_text(json.dumps({"0,1": p.pid}))
        for _ in range(600):
            if (out / "started").exists():
                break
            time.sleep(0.05)
        assert (out / "started").exists(), (tmp_path / "log").read_text()
        for core in ["1", "0,1"]:
            r = subprocess.run([sys.executable, script, "start", "--core", core, "--queue", str(queue)],
                               capture_output=True, text=True, env=env)
            assert r.returncode == 1 and f"error: core {core}: queue runner {p.pid} (core 0,1) is on it" in r.stderr
        r = subprocess.run([sys.executable, script, "stop", "--core", "1", "--queue", str(queue)], capture_output=True,
                           text=True, env=env)
        assert f"stopping queue runner {p.pid} (core 0,1)" in r.stdout
        assert p.wait(timeout=60) == 0
    finally:
        p.kill()
    log = (tmp_path / "log").read_text()
    assert "--cores 0 1 --threads 2" in log and "core 0,1: stopped" in log, log
