"""Deployment files against the real tools we have: docker-compose 1.29 (`config -q`) and the
compose services run as local processes; kustomize (kubectl) + kubernetes-validate for the
Kubernetes manifests; and the cross-checks that keep compose, Kubernetes and the CLI in step."""

from __future__ import annotations

import json
import shutil
import subprocess
import uuid

import pytest
import torch

from tests.conftest import REPO
from tests.integration.cluster_procs import REDIS_URL, TINY
from tests.integration.compose_local import COMPOSE, LocalCompose

needs_compose = pytest.mark.skipif(shutil.which("docker-compose") is None,
                                   reason="Debian's docker-compose is not installed; .ci/run installs it")


@needs_compose
def test_compose_file_is_valid_for_a_real_compose_implementation():
    r = subprocess.run(["docker-compose", "-f", str(COMPOSE), "config", "-q"], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr


@needs_compose
def test_compose_services_run_as_local_processes_train_and_a_restarted_learner_resumes(tmp_path):
    from cluster.store import Store

    run_id = f"test-compose-{uuid.uuid4().hex[:8]}"
    per_iteration = 8 * 32  # TINY: 8 envs x 32 steps
    learner_env = {"AMPRL_SET": " ".join(TINY), "AMPRL_MAX_SAMPLES": str(4 * per_iteration)}
    c = LocalCompose(tmp_path, REDIS_URL, run_id, extra_env={"learner": learner_env})
    assert set(c.services) == {"learner", "replay", "discriminator", "actor"}
    run = tmp_path / "runs" / "compose"
    try:
        c.up()
        learner = c.procs["learner"]
        assert learner.wait(timeout=240) == 0, c.log("learner")[-3000:]  # stops by itself at max samples
        rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
        assert [r["iteration"] for r in rows] == [1, 2, 3, 4]
        # `restart: unless-stopped` + --resume-existing: the same command continues the run (incarnation + 1)
        c.extra_env["learner"] = {**learner_env, "AMPRL_MAX_SAMPLES": str(6 * per_iteration)}
        again = subprocess.run(c.command("learner"), cwd=tmp_path, env=c.env("learner"), capture_output=True,
                               text=True, timeout=240)
        assert again.returncode == 0, again.stdout[-2000:] + again.stderr[-2000:]
    finally:
        c.down()
        Store(REDIS_URL, run_id).clear_run()
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [1, 2, 3, 4, 5, 6]
    ckpt = torch.load(run / "checkpoint.pt", weights_only=True)["counters"]
    assert ckpt["incarnation"] == 1 and ckpt["samples"] == 6 * per_iteration
    assert (run / "discriminator.pt").exists()
    history = [json.loads(x) for x in (run / "history.jsonl").read_text().splitlines()]
    assert [h["event"] for h in history][:2] == ["start", "resume"]
    assert "SERVING" not in c.log("actor")  # (the actor has no server; it only streams)
    assert "stopped" in c.log("actor") and "replay stopped" in c.log("replay")


def test_every_compose_env_name_is_an_option_of_the_command_it_configures():
    """An env var the CLI does not read would be silently ignored in a container."""
    from tests.integration.compose_local import resolved

    if shutil.which("docker-compose") is None:
        pytest.skip("docker-compose not installed")
    spec = resolved()
    envvars = cli_envvars()
    for name, s in spec["services"].items():
        if s.get("image") != "amprl:latest":
            continue
        cmd = s["command"][0]
        unknown = {k for k in s["environment"] if k not in envvars[cmd] and k not in GLOBAL_ENV}
        assert not unknown, f"compose service {name}: `amprl {cmd}` reads no {sorted(unknown)}"


# read by the process itself, not by a flag
GLOBAL_ENV = {"AMPRL_TOKEN", "AMPRL_LOG_LEVEL"}


def cli_envvars() -> dict[str, set[str]]:
    """command name → the environment variables its options read (from the real typer/click app)."""
    import typer

    from amprl.cli.main import app

    group = typer.main.get_command(app)
    out = {}
    for name, cmd in group.commands.items():
        out[name] = {e for p in cmd.params for e in ([p.envvar] if isinstance(p.envvar, str) else (p.envvar or []))}
    return out
