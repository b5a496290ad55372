"""`amprl cluster up` and `amprl train`: the same flags for the same things; and a supervisor that stops,
with one line naming the role, when a role's restart budget is spent."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from tests.conftest import DEEPMIMIC_CLIPS, REPO
from tests.integration.cluster_procs import TINY

CLIP = next(c for c in DEEPMIMIC_CLIPS if c.name == "humanoid3d_walk.txt")


def options(command: list[str]) -> dict[str, tuple[str, ...]]:
    import typer

    from amprl.cli.main import app

    cmd = typer.main.get_command(app)
    for name in command:
        cmd = cmd.commands[name]
    return {p.name: tuple(sorted(p.opts)) for p in cmd.params if p.opts and p.help}


def test_cluster_up_takes_the_clip_task_config_and_set_flags_of_train():
    train, up = options(["train"]), options(["cluster", "up"])
    for name in ("motion", "task", "config", "overrides", "max_samples", "seed", "out", "overwrite"):
        assert name in up and up[name] == train[name], (name, up.get(name), train.get(name))


def test_cluster_up_refuses_a_new_clip_or_task_on_resume(tmp_path):
    r = subprocess.run([sys.executable, "-m", "amprl.cli.main", "cluster", "up", "--resume", "--out", str(tmp_path),
                        "--motion", "deepmimic:walk"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--resume continues a run with its saved clips" in r.stderr, r.stderr


def test_a_spent_restart_budget_stops_the_cluster_with_one_line_naming_the_role(tmp_path):
    run = tmp_path / "run"
    env = {**os.environ, "AMPRL_STATE_DIR": str(tmp_path / "state"), "PYTHONUNBUFFERED": "1"}
    sets = [a for s in [*TINY, "cluster.restart_budget=0", "cluster.replay_port=0", "cluster.learner_port=0",
                        "cluster.discriminator_port=0"] for a in ("--set", s)]
    up = subprocess.Popen([sys.executable, "-m", "amprl.cli.main", "cluster", "up", "--actors", "1", "--max-samples",
                           "10000000", "--out", str(run), "--task", "style", "--motion", str(CLIP), *sets], cwd=REPO, env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        while not (run / "metrics.jsonl").exists() or not (run / "metrics.jsonl").read_text().strip():
            assert up.poll() is None and time.monotonic() < deadline, up.communicate()
            time.sleep(0.2)
        st = json.loads(subprocess.run([sys.executable, "-m", "amprl.cli.main", "cluster", "status", "--json"], cwd=REPO,
                                       env=env, capture_output=True, text=True, timeout=60, check=True).stdout)
        os.kill(st["roles"]["replay"]["pid"], signal.SIGKILL)
        out, err = up.communicate(timeout=120)
    finally:
        if up.poll() is None:
            up.kill()
            up.wait()
    errors = [x for x in err.splitlines() if x.startswith("error:")]
    assert up.returncode == 2, err[-2000:]
    assert len(errors) == 1 and errors[0].startswith("error: replay exited (exit code -9) and its restart budget (0) "
                                                     "is spent: the cluster stops"), err[-2000:]
    import yaml

    saved = yaml.safe_load((run / "config.yaml").read_text())  # --motion and --task reached the run's config
    assert saved["motion"]["clips"] == [str(CLIP)] and saved["task"]["name"] == "style"
    assert (run / "checkpoint.pt").exists()  # the learner was stopped cleanly on the way down
