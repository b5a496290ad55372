"""The service the way supervisors run it: roles started one by one from docker-compose.yml's commands and
environment, replicas, kill -9 and restart as a restart policy would, SIGTERM in every state an actor can be
in. Real processes, real gRPC on loopback, real Redis."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import REPO
from tests.integration.cluster_procs import REDIS_URL, TINY, Procs, free_port, wait_for
from tests.integration.compose_local import LocalCompose
from tests.integration.test_replay_wire import openssl, pki  # noqa: F401  (pki: a CA and certificates made here)

pytestmark = pytest.mark.slow
STOP_WITHIN_S = 5.0


def publish_run(store, run_dir: Path, *sets: str):
    """What a learner does first: the run's config and the first policy version in Redis."""
    from amprl.builder import build_models, build_motion_library, model_dims
    from amprl.config import Config

    cfg = Config.load(None, [*TINY, *sets])
    lib = build_motion_library(cfg)
    policy, _, _ = build_models(cfg, model_dims(cfg, lib.character), lib)
    store.put_config(cfg, str(run_dir))
    store.publish("policy", (0, 0), policy.state_dict())
    return cfg


def sigterm_and_time(p: subprocess.Popen) -> float:
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    try:
        p.wait(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
        return float("inf")
    return time.monotonic() - t0


def sample_batch(address: str, transitions: int, timeout: float = 120.0):
    from amprl.config import ClusterConfig
    from amprl.v1 import amprl_pb2 as pb
    from amprl.v1 import amprl_pb2_grpc as pb_grpc
    from cluster.rpc import channel

    stub = pb_grpc.ReplayStub(channel(ClusterConfig(), address))
    return stub.SamplePPO(pb.SamplePPORequest(min_transitions=transitions, learner_version=pb.PolicyVersion(),
                                              max_policy_lag=0), timeout=timeout)


# ---------------------------------------------------------------------------------------- replicas
def test_two_actor_replicas_started_with_the_compose_environment_send_different_transitions(tmp_path):
    from amprl.builder import model_dims
    from amprl.character import load_character
    from cluster.store import Store
    from cluster.wire import segment_from_proto

    run_id = f"test-replicas-{uuid.uuid4().hex[:8]}"
    c = LocalCompose(tmp_path, REDIS_URL, run_id)
    store = Store(REDIS_URL, run_id)
    procs = []
    try:
        cfg = publish_run(store, tmp_path / "runs" / "compose")
        procs.append(subprocess.Popen(c.command("replay"), cwd=tmp_path, env=c.env("replay"),
                                      stdout=open(tmp_path / "logs" / "replay.log", "w"), stderr=subprocess.STDOUT))
        wait_for(lambda: c.healthy("replay"), 60, "the replay", procs[0], tmp_path / "logs" / "replay.log")
        for i in range(2):  # two replicas of the compose service: the same command and environment
            env = {**c.env("actor"), "AMPRL_METRICS_PORT": str(free_port())}  # (each container has its own ports)
            procs.append(subprocess.Popen(c.command("actor"), cwd=tmp_path, env=env,
                                          stdout=open(tmp_path / "logs" / f"actor-{i}.log", "w"), stderr=subprocess.STDOUT))
        per_actor = cfg.env.num_envs // cfg.cluster.actors * cfg.train.steps_per_iteration
        dims = model_dims(cfg, load_character())
        by_actor: dict[str, dict[int, list]] = {}
        deadline = time.monotonic() + 120
        # one replica may fill a batch before the other has sent: sample until both have been seen
        while len(by_actor) < 2 and time.monotonic() < deadline:
            resp = sample_batch(f"127.0.0.1:{c.ports['replay'][50051]}", per_actor)
            for s in (segment_from_proto(s, dims, cfg.train.steps_per_iteration) for s in resp.segments):
                by_actor.setdefault(s.actor_id, {}).setdefault(s.env_index, []).append(s)
    finally:
        for p in procs:
            p.kill()
            p.wait()
        store.clear_run()
    assert len(by_actor) == 2, sorted(by_actor)
    a, b = by_actor.values()
    assert sorted(a) == sorted(b)
    for k in a:  # env k of one replica vs env k of the other, every segment seen: different states and noise
        for sa in a[k]:
            for sb in b[k]:
                assert not np.array_equal(sa.obs[0], sb.obs[0]), k
                assert not np.array_equal(sa.actions, sb.actions), k


# ---------------------------------------------------------------------------------------- learner restarts
def test_a_learner_killed_mid_update_restarts_with_the_same_command_and_trains_within_30_s(tmp_path):
    """Killed mid-update before its first checkpoint (started again, same run id), then killed mid-update
    after one (resumed); each time the restarted learner trains its next iteration within 30 s, nothing is
    double-consumed, and the metrics rows are one per iteration. A folder of another run is refused."""
    p = Procs(tmp_path, sets=["train.checkpoint_every=3"])
    try:
        p.learner("--resume-existing")
        p.wait_healthy("learner")
        p.replay_server()
        p.wait_healthy("replay")
        p.discriminator()
        p.actor("actor-0")
        p.actor("actor-1")
        p.wait_rows(1)

        def kill_mid_update():
            p.kill_while("learner", lambda: p.store.learner_busy() is not None, 120, "the learner mid-update")
            assert p.store.learner_busy() is not None  # the mark outlives a kill -9: the restart must not wait on it

        kill_mid_update()
        assert not (p.run_dir / "checkpoint.pt").exists()
        other = subprocess.run([sys.executable, "-m", "amprl.cli.main", "learner", "--redis-url", p.redis_url, "--run-id",
                                f"other-{uuid.uuid4().hex[:6]}", "--out", str(p.run_dir), "--resume-existing", "--replay",
                                p.replay, "--port", str(free_port())], cwd=REPO, capture_output=True, text=True, timeout=120)
        assert other.returncode == 2 and "never checkpointed" in other.stderr, other.stderr
        t0 = time.monotonic()
        p.learner("--resume-existing")  # what `restart: unless-stopped` runs: the same command
        wait_for(lambda: any(h["event"] == "restart" for h in history(p.run_dir)) and p.rows(), 30,
                 "the first iteration of the restarted learner", p.procs["learner"], p.logs / "learner.log")
        first_restart_s = time.monotonic() - t0
        p.wait_rows(4)  # the checkpoint at iteration 3 is there
        kill_mid_update()
        done = len(p.rows())
        t0 = time.monotonic()
        p.learner("--resume-existing")
        wait_for(lambda: len(p.rows()) > 3 and any(h["event"] == "resume" for h in history(p.run_dir))
                 and p.rows()[-1]["iteration"] >= 4 and p.rows()[-1]["wall_time"] > time.time() - 30, 30,
                 "the next iteration of the resumed learner", p.procs["learner"], p.logs / "learner.log")
        resume_s = time.monotonic() - t0
        p.wait_rows(max(done, 4) + 1)
        info = p.replay_info()
    finally:
        p.close()
    print(f"restart before the first checkpoint: {first_restart_s:.1f} s; resume: {resume_s:.1f} s")
    assert first_restart_s < 30 and resume_s < 30
    assert info.double_consumed_total == 0
    rows = Procs.rows(p)
    assert [r["iteration"] for r in rows] == list(range(1, len(rows) + 1))
    assert [h["event"] for h in history(p.run_dir)] == ["start", "restart", "resume"]


def history(run_dir: Path) -> list[dict]:
    f = run_dir / "history.jsonl"
    return [json.loads(x) for x in f.read_text().splitlines()] if f.exists() else []


# ---------------------------------------------------------------------------------------- actors stop
def heartbeat_steps(p: Procs) -> int:
    return sum(a.get("env_steps", 0) for a in p.store.live_actors().values())


def stops_within_5_s_while(p: Procs, waiting_line: str, what: str) -> None:
    """Start an actor, wait until its log shows ``waiting_line``, SIGTERM it: exit 0 within 5 s."""
    try:
        a = p.actor()
        wait_for(lambda: waiting_line in p.log("actor-0"), 60, what, a, p.logs / "actor-0.log")
        took = sigterm_and_time(a)
    finally:
        p.close()
    assert took < STOP_WITHIN_S and a.returncode == 0, (took, p.log("actor-0")[-1000:])


def test_an_actor_waiting_for_its_run_s_config_stops_on_sigterm_within_5_s(tmp_path):
    stops_within_5_s_while(Procs(tmp_path), "no config in Redis", "the actor to wait for the config")


def test_an_actor_waiting_for_a_policy_version_stops_on_sigterm_within_5_s(tmp_path):
    from amprl.config import Config

    p = Procs(tmp_path)
    p.store.put_config(Config.load(None, TINY), str(p.run_dir))  # a config, no policy yet
    stops_within_5_s_while(p, "no policy published yet", "the actor to wait for a version")


def test_an_actor_holding_a_rollout_for_a_replay_that_is_not_there_stops_within_5_s_and_counts_it_dropped(tmp_path):
    p = Procs(tmp_path)
    try:
        publish_run(p.store, p.run_dir)
        a = p.actor()  # its replay address has nobody behind it: the sender reconnects with backoff
        wait_for(lambda: heartbeat_steps(p) > 0 and "reconnecting" in p.log("actor-0"), 90,
                 "a rollout collected and a failed stream", a, p.logs / "actor-0.log")
        took = sigterm_and_time(a)
    finally:
        p.close()
    assert took < STOP_WITHIN_S and a.returncode == 0, (took, p.log("actor-0")[-1000:])
    assert "unacknowledged, dropped" in p.log("actor-0").splitlines()[-1]


def blocked(p: Procs, actor: subprocess.Popen) -> bool:
    """The replay's queue is full and ``actor`` has collected two rollouts more than it holds."""
    info = p.replay_info()
    return info.queue_transitions >= info.queue_capacity_transitions and any(
        a.get("env_steps", 0) >= info.queue_capacity_transitions + 2 * a["num_envs"] * 32
        for a in p.store.live_actors().values() if a.get("pid") == actor.pid)


def test_an_actor_streaming_against_back_pressure_then_losing_its_replay_stops_on_sigterm_within_5_s(tmp_path):
    p = Procs(tmp_path)
    try:
        publish_run(p.store, p.run_dir, "cluster.max_policy_lag=1000", "cluster.queue_capacity_batches=1")
        p.replay_server()
        p.wait_healthy("replay")
        a = p.actor()
        # the queue holds one batch: the replay blocks the stream, the actor's window fills, send() blocks
        wait_for(lambda: blocked(p, a), 90, "back-pressure on the actor", a, p.logs / "actor-0.log")
        streaming = sigterm_and_time(a)
        a = p.actor("actor-1")
        wait_for(lambda: blocked(p, a), 90, "back-pressure again", a, p.logs / "actor-1.log")
        p.kill("replay")  # (and no learner: nothing will ever take what the actor holds)
        time.sleep(1.0)
        gone = sigterm_and_time(a)
    finally:
        p.close()
    assert streaming < STOP_WITHIN_S and gone < STOP_WITHIN_S, (streaming, gone, p.log("actor-1")[-1000:])
    assert p.procs["actor-0"].returncode == 0 and a.returncode == 0


def test_an_actor_whose_redis_went_away_stops_on_sigterm_within_5_s(tmp_path):
    import shutil

    from cluster.launcher import start_redis

    assert shutil.which("redis-server")
    redis, url = start_redis(tmp_path)
    p = Procs(tmp_path, redis_url=url)
    try:
        publish_run(p.store, p.run_dir)
        p.replay_server()
        p.wait_healthy("replay")
        a = p.actor()
        wait_for(lambda: heartbeat_steps(p) > 0, 90, "a rollout", a, p.logs / "actor-0.log")
        redis.kill()
        redis.wait()
        time.sleep(1.5)  # the actor is now inside Redis's retries (cluster.redis_outage_seconds = 10)
        took = sigterm_and_time(a)
    finally:
        p.close()
        if redis.poll() is None:
            redis.kill()
    assert took < STOP_WITHIN_S and a.returncode == 0, (took, p.log("actor-0")[-1000:])


def test_an_actor_with_a_wrong_token_exits_2_with_one_line_naming_the_replay(tmp_path):
    (tmp_path / "right").write_text("the-right-token\n")
    (tmp_path / "wrong").write_text("a-wrong-token\n")
    p = Procs(tmp_path)
    try:
        publish_run(p.store, p.run_dir)
        p.replay_server_with("--token-file", str(tmp_path / "right"))
        p.wait_healthy("replay")  # (health checks need no token)
        a = p.actor("actor-0", "--token-file", str(tmp_path / "wrong"))
        code = a.wait(timeout=60)
    finally:
        p.close()
    log = p.log("actor-0")
    errors = [x for x in log.splitlines() if x.startswith("error:")]
    assert code == 2, log[-2000:]
    assert errors == [f"error: replay at {p.replay}: the token was refused (missing or wrong bearer token)"], log[-2000:]
    assert log.count(" ERROR ") == 0  # refused once, not retried


@pytest.fixture(scope="module")
def other_ca(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("other-ca")
    openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", "2",
            "-subj", "/CN=amprl-some-other-ca", cwd=d)
    return d / "ca.pem"


def test_an_actor_whose_tls_handshake_fails_exits_2_naming_the_replay(tmp_path, pki, other_ca):  # noqa: F811
    p = Procs(tmp_path)
    try:
        publish_run(p.store, p.run_dir)
        p.replay_server_with("--tls-cert", str(pki / "server.pem"), "--tls-key", str(pki / "server.key"))
        a = p.actor("actor-0", "--tls-ca", str(other_ca))  # trusts another CA: the server's certificate fails
        code = a.wait(timeout=60)
    finally:
        p.close()
    log = p.log("actor-0")
    errors = [x for x in log.splitlines() if x.startswith("error:")]
    assert code == 2, log[-2000:]
    assert len(errors) == 1 and errors[0].startswith(f"error: replay at {p.replay}: the TLS handshake failed"), log[-2000:]


# ---------------------------------------------------------------------------------------- cluster up supervises
def test_cluster_up_restarts_each_role_killed_in_turn_and_trains_on_with_every_iteration_once(tmp_path):
    run = tmp_path / "run"
    per_iteration = 8 * 32
    # no sample cap for the kills to race: 150 iterations, then 300, were reached before the last kill on a loaded core
    # (2026-12-24; 2026-12-25, two test workers on one core); after the last recovery, Ctrl-C ends the cluster
    cap = 100_000
    env = {**os.environ, "AMPRL_STATE_DIR": str(tmp_path / "state"), "PYTHONUNBUFFERED": "1"}
    sets = [a for s in [*TINY, "train.checkpoint_every=2", "cluster.restart_backoff_seconds=0.2", "cluster.replay_port=0",
                        "cluster.learner_port=0", "cluster.discriminator_port=0"] for a in ("--set", s)]
    up = subprocess.Popen([sys.executable, "-m", "amprl.cli.main", "cluster", "up", "--actors", "2", "--max-samples",
                           str(cap * per_iteration), "--out", str(run), *sets], cwd=REPO, env=env,
                          stdout=open(tmp_path / "up.log", "w"), stderr=subprocess.STDOUT)
    killed, recovery = [], {}
    try:
        def rows():
            f = run / "metrics.jsonl"
            return [json.loads(x) for x in f.read_text().splitlines() if x.endswith("}")] if f.exists() else []

        def status():
            r = subprocess.run([sys.executable, "-m", "amprl.cli.main", "cluster", "status", "--json"], cwd=tmp_path,
                               env=env, capture_output=True, text=True, timeout=60)
            assert r.returncode == 0, r.stderr
            return json.loads(r.stdout)

        wait_for(lambda: len(rows()) >= 2, 180, "two iterations", up, tmp_path / "up.log")
        for role in ("learner", "replay", "discriminator", "actor"):
            st = status()  # no argument: the cluster running on this machine
            pid = (st["roles"][role]["pid"] if role != "actor" else next(iter(st["actors"].values()))["pid"])
            n = len(rows())
            t_kill, wall_kill = time.monotonic(), time.time()
            os.kill(pid, signal.SIGKILL)
            killed.append(role)
            # the learner's old rows past its checkpoint are superseded, so "new" is by wall time, not by count
            wait_for(lambda: (rows() and rows()[-1]["wall_time"] > wall_kill + 1.0) or up.poll() is not None, 120,
                     f"the first iteration after {role} was killed", None, tmp_path / "up.log")
            recovery[role] = time.monotonic() - t_kill
            wait_for(lambda: f"restarted {role}" in (tmp_path / "up.log").read_text() or up.poll() is not None, 60,
                     f"the restart of {role}", None, tmp_path / "up.log")
            st = status()  # (the last one, after the actor's restart, has every count)
            wait_for(lambda: len(rows()) >= n + 2 or up.poll() is not None, 120, f"training after {role} was killed",
                     None, tmp_path / "up.log")
            if up.poll() is not None:
                break
        if up.poll() is None:
            up.send_signal(signal.SIGINT)  # Ctrl-C: the learner finishes its iteration and checkpoints
        code = up.wait(timeout=120)
    finally:
        if up.poll() is None:  # (a failure on the way: Ctrl-C, so that cluster up stops the roles it started)
            up.send_signal(signal.SIGINT)
            up.wait(timeout=60)
    log = (tmp_path / "up.log").read_text()
    print("kill -9 to the next trained iteration, s:", {k: round(v, 1) for k, v in recovery.items()})
    assert code == 0 and killed == ["learner", "replay", "discriminator", "actor"], log[-3000:]
    r = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [m["iteration"] for m in r] == list(range(1, len(r) + 1)) and len(r) < cap, log[-3000:]
    assert r[-1]["samples"] == len(r) * per_iteration
    assert "cluster stopped (learner exit code 0)" in log, log[-3000:]
    counts = {k.split("-")[0]: v["count"] for k, v in st["restarts"].items()}
    assert counts == {"learner": 1, "replay": 1, "discriminator": 1, "actor": 1}, st["restarts"]
    for role in ("learner", "replay", "discriminator", "actor"):
        assert f"restarted {role}" in log, log[-3000:]
    run_id = json.loads((run / "cluster.json").read_text())["run_id"]
    assert not (tmp_path / "state" / "clusters" / f"{run_id}.json").exists()  # unregistered at the end
