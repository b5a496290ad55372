"""Ray: a real local Ray cluster (a head and a worker node on this machine, `ray start`) runs a sweep
(interrupted, resumed, finished: the results table) and a `cluster up --ray` run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from tests.conftest import REPO
from tests.integration.cluster_procs import TINY, free_port

RAY = Path(sys.executable).parent / "ray"
# shared/STACK.md: a local head needs auth off; two nodes on one machine need the multi-node switch
ENV = {**os.environ, "RAY_AUTH_MODE": "disabled", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "1", "PYTHONUNBUFFERED": "1"}


@pytest.fixture(scope="module")
def ray_cluster():
    port = free_port()
    common = ["--node-ip-address", "127.0.0.1", "--num-cpus", "2", "--object-store-memory", str(100 * 2**20)]
    subprocess.run([str(RAY), "start", "--head", "--port", str(port), "--include-dashboard", "false",
                    "--disable-usage-stats", *common], env=ENV, check=True, capture_output=True, timeout=120)
    address = f"127.0.0.1:{port}"
    try:
        subprocess.run([str(RAY), "start", "--address", address, *common], env=ENV, check=True, capture_output=True,
                       timeout=120)
        deadline = time.monotonic() + 60
        while True:
            out = subprocess.run([str(RAY), "status", "--address", address], env=ENV, capture_output=True, text=True).stdout
            if out.count("node_") >= 2:
                break
            assert time.monotonic() < deadline, out
            time.sleep(1)
        yield address
    finally:
        subprocess.run([str(RAY), "stop", "--force"], env=ENV, capture_output=True, timeout=120)


def amprl(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "amprl.cli.main", *map(str, args)], cwd=REPO, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)


def test_a_two_trial_sweep_on_two_ray_nodes_resumes_after_ctrl_c_and_prints_its_table(tmp_path, ray_cluster):
    sweep = {"name": "tiny", "samples": 4096, "metric": "pose_error_m", "eval_episodes": 2,
             "base": {**{s.split("=")[0]: yaml.safe_load(s.split("=", 1)[1]) for s in TINY}, "train.checkpoint_every": 1},
             "grid": {"amp.learning_rate": [1.0e-5, 1.0e-4]}}
    f = tmp_path / "sweep.yaml"
    f.write_text(yaml.safe_dump(sweep))
    out = tmp_path / "out"
    runs = out / "tiny" / "runs"
    first = amprl("sweep", f, "--out", out, "--address", ray_cluster)
    deadline = time.monotonic() + 240
    while not any(len((d / "metrics.jsonl").read_text().splitlines()) >= 3 for d in runs.glob("*") if (d / "metrics.jsonl").exists()):
        assert first.poll() is None and time.monotonic() < deadline, first.communicate()[0][-3000:]
        time.sleep(0.5)
    first.send_signal(signal.SIGINT)  # Ctrl-C mid-sweep
    text1 = first.communicate(timeout=240)[0]
    assert first.returncode == 130 and "--resume" in text1, text1[-3000:]
    second = amprl("sweep", f, "--out", out, "--address", ray_cluster, "--resume")
    text = second.communicate(timeout=600)[0]
    assert second.returncode == 0, text[-3000:]
    rows = json.loads((out / "tiny" / "results.json").read_text())
    assert sorted(r["trial"] for r in rows) == ["learning_rate=0.0001-r0", "learning_rate=1e-05-r0"]
    for r in rows:
        assert r["samples"] == 4096 and 0 < r["pose_error_m"] < 1 and r["error"] is None
        run = Path(r["run_dir"])
        iters = [json.loads(x)["iteration"] for x in (run / "metrics.jsonl").read_text().splitlines()]
        assert iters == list(range(1, 17)), iters  # each iteration once, across the interruption
    events = [json.loads(x)["event"] for r in rows for x in (Path(r["run_dir"]) / "history.jsonl").read_text().splitlines()]
    assert "resume" in events  # at least the interrupted trial continued from its checkpoint
    assert "sweep tiny" in text and "best: " in text and "pose err (m)" in text
    best = min(rows, key=lambda r: r["pose_error_m"])
    assert f"best: {best['trial']}" in text


def test_cluster_up_on_ray_places_every_role_and_trains(tmp_path, ray_cluster):
    run = tmp_path / "run"
    sets = [a for s in TINY for a in ("--set", s)]
    p = amprl("cluster", "up", "--ray", ray_cluster, "--actors", "1", "--max-samples", "1536", "--out", run, *sets,
              "--set", "cluster.replay_port=0", "--set", "cluster.learner_port=0", "--set", "cluster.discriminator_port=0")
    text = p.communicate(timeout=300)[0]
    assert p.returncode == 0, text[-3000:]
    assert text.count("on Ray)") == 3 and "127.0.0.1:" in text
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == list(range(1, 7))
    assert "actor" in (run / "logs" / "actor-0.log").read_text()
    assert (run / "discriminator.pt").exists()
