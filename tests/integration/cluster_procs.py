"""Helpers for the service tests: each role as a real `amprl <role>` subprocess, against the real
Redis on loopback (``AMPRL_TEST_REDIS_URL``, default redis://127.0.0.1:6379/0) under a run id of
its own, so tests never see each other's keys."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

from tests.conftest import REPO

REDIS_URL = os.environ.get("AMPRL_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")
# (train.overlap=false: where these tests compare the embedded trainer with the cluster at lag 0, it is the serial
# reference; the cluster's roles do not read it)
TINY = ["env.num_envs=8", "train.steps_per_iteration=32", "ppo.hidden=[64,64]", "amp.hidden=[64,64]",
        "amp.replay_size=5000", "train.torch_threads=1", "train.overlap=false"]


def sigint_ignored() -> None:
    """``preexec_fn``: start a child the way a shell starts a background job without job control
    (SIGINT ignored), so that Ctrl-C handling is tested from there too."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def interrupt(p: subprocess.Popen, timeout: float = 180.0) -> tuple[str, str]:
    """Ctrl-C a `cluster up` / `train` process and collect its output. If it has not stopped within
    ``timeout`` it is SIGKILLed (a `cluster up`'s roles then get SIGTERM: they die with their
    launcher), so a failing test leaves nothing running."""
    p.send_signal(signal.SIGINT)
    try:
        return p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        raise AssertionError(f"did not stop within {timeout:.0f} s of Ctrl-C (killed):\n{(out or '')[-2000:]}\n{(err or '')[-2000:]}")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Procs:
    """The roles of one test cluster; everything is killed and its Redis keys removed at close."""

    def __init__(self, tmp: Path, sets: list[str] = (), env: dict | None = None, redis_url: str = REDIS_URL):
        self.tmp, self.run_id, self.redis_url = tmp, f"test-{uuid.uuid4().hex[:10]}", redis_url
        self.run_dir = tmp / "run"
        self.ports = {r: free_port() for r in ("replay", "learner", "discriminator")}
        self.replay = f"127.0.0.1:{self.ports['replay']}"
        self.sets = [*TINY, *sets]
        self.env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs = tmp / "logs"
        self.logs.mkdir(exist_ok=True)
        from cluster.store import Store

        self.store = Store(redis_url, self.run_id)

    def start(self, name: str, *args) -> subprocess.Popen:
        role = name.split("-")[0]
        cmd = [sys.executable, "-m", "amprl.cli.main", role, "--redis-url", self.redis_url, "--run-id", self.run_id, *args]
        p = subprocess.Popen(cmd, cwd=REPO, env=self.env, stdout=open(self.logs / f"{name}.log", "a"),
                             stderr=subprocess.STDOUT)
        self.procs[name] = p
        return p

    def learner(self, *extra, resume=False, max_samples=100_000_000):
        where = ["--resume", str(self.run_dir)] if resume else ["--out", str(self.run_dir)]
        sets = [] if resume else [a for s in self.sets for a in ("--set", s)]
        return self.start("learner", *where, "--replay", self.replay, "--port", str(self.ports["learner"]),
                          "--max-samples", str(max_samples), *sets, *extra)

    def replay_server(self):
        return self.start("replay", "--port", str(self.ports["replay"]))

    def replay_server_with(self, *extra):
        return self.start("replay", "--port", str(self.ports["replay"]), *extra)

    def discriminator(self):
        return self.start("discriminator", "--replay", self.replay, "--port", str(self.ports["discriminator"]))

    def actor(self, name="actor-0", *extra):
        return self.start(name, "--replay", self.replay, *extra)

    def kill(self, name: str) -> None:
        p = self.procs.pop(name)
        p.send_signal(signal.SIGKILL)
        p.wait()

    def kill_while(self, name: str, condition, timeout: float, what: str) -> None:
        """SIGKILL ``name`` at a moment ``condition()`` holds: the process is frozen (SIGSTOP) before the check,
        so it cannot leave that state between the check and the kill; if it was not there, it goes on (SIGCONT)
        and the check is tried again, for at most ``timeout`` seconds."""
        p = self.procs[name]
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if p.poll() is not None:
                raise AssertionError(f"{name} exited (rc {p.returncode}) before {what}:\n{self.log(name)[-3000:]}")
            p.send_signal(signal.SIGSTOP)
            if condition():
                self.kill(name)
                return
            p.send_signal(signal.SIGCONT)
            time.sleep(0.05)
        raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}:\n{self.log(name)[-3000:]}")

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text()

    def rows(self) -> list[dict]:
        p = self.run_dir / "metrics.jsonl"
        if not p.exists():
            return []
        return [json.loads(x) for x in p.read_text().splitlines() if x.strip().endswith("}")]

    def wait_rows(self, n: int, timeout: float = 180.0) -> list[dict]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            rows = self.rows()
            if len(rows) >= n:
                return rows
            dead = {k: p.returncode for k, p in self.procs.items() if p.poll() is not None and k == "learner"}
            if dead and len(rows) < n:
                raise AssertionError(f"learner exited {dead}: {self.log('learner')[-2000:]}")
            time.sleep(0.1)
        raise AssertionError(f"only {len(self.rows())} metrics rows after {timeout} s; learner log:\n"
                             f"{self.log('learner')[-2000:]}")

    def replay_info(self):
        from amprl.config import ClusterConfig
        from amprl.v1 import amprl_pb2 as pb
        from amprl.v1 import amprl_pb2_grpc as pb_grpc
        from cluster.rpc import channel

        return pb_grpc.ReplayStub(channel(ClusterConfig(), self.replay)).Info(pb.InfoRequest(), timeout=10)

    def wait_healthy(self, role: str, timeout: float = 120.0) -> None:
        from amprl.config import ClusterConfig
        from cluster.rpc import channel, wait_healthy

        wait_healthy(channel(ClusterConfig(), f"127.0.0.1:{self.ports[role]}"), timeout=timeout)

    def servers(self) -> None:
        """Learner, replay and discriminator, each healthy before the next (the order compose starts them in)."""
        self.learner()
        self.wait_healthy("learner")
        self.replay_server()
        self.wait_healthy("replay")
        self.discriminator()

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
        for p in self.procs.values():
            p.wait()
        if self.redis_url == REDIS_URL:  # (a test's own redis-server goes with its keys)
            self.store.clear_run()


def wait_for(cond, timeout: float, what: str, proc: subprocess.Popen | None = None, log: Path | None = None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = cond()
        if got:
            return got
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"exited {proc.returncode} while waiting for {what}: "
                                 f"{log.read_text()[-2000:] if log else ''}")
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}: {log.read_text()[-2000:] if log else ''}")
