"""Redis outages, with every role a real process on a redis-server of the test's own: a restart is
ridden out; when Redis dies together with the roles (their launcher was killed) they still stop
cleanly; when it stays down the roles stop with one line that names Redis, not a traceback."""

from __future__ import annotations

import shutil
import signal
import subprocess
import time

import pytest

from tests.integration.cluster_procs import Procs, free_port


class RedisServer:
    def __init__(self, tmp):
        self.port, self.tmp = free_port(), tmp
        self.url = f"redis://127.0.0.1:{self.port}/0"
        self.proc = None
        self.start()

    def start(self):
        exe = shutil.which("redis-server")
        assert exe, "redis-server is not installed: apt-get install redis-server (the .ci/run step)"
        self.proc = subprocess.Popen([exe, "--port", str(self.port), "--bind", "127.0.0.1", "--save", "",
                                      "--appendonly", "no"], stdout=open(self.tmp / "redis.log", "a"),
                                     stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 20
        while subprocess.run(["redis-cli", "-p", str(self.port), "ping"], capture_output=True).stdout != b"PONG\n":
            assert time.monotonic() < deadline and self.proc.poll() is None, "redis-server did not start"
            time.sleep(0.05)

    def kill(self):
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()


@pytest.fixture
def own_redis(tmp_path):
    r = RedisServer(tmp_path)
    yield r
    if r.proc.poll() is None:
        r.kill()


def start_cluster(tmp_path, redis, sets=()):
    c = Procs(tmp_path, sets=list(sets), redis_url=redis.url)
    c.learner()
    c.wait_healthy("learner")
    c.replay_server()
    c.wait_healthy("replay")
    c.discriminator()
    c.wait_healthy("discriminator")
    c.actor("actor-0")
    c.wait_rows(2)
    return c


def wait_exit(c: Procs, name: str, timeout: float = 60.0) -> int:
    try:
        return c.procs[name].wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"{name} still running {timeout:.0f} s later:\n{c.log(name)[-2000:]}") from None


def test_every_role_rides_out_a_redis_restart_and_training_goes_on(tmp_path, own_redis):
    c = start_cluster(tmp_path, own_redis)
    try:
        own_redis.kill()
        time.sleep(1.0)  # (every key is gone with it: no persistence)
        own_redis.start()
        n = len(c.rows())
        c.wait_rows(n + 3, timeout=120)
        assert all(p.poll() is None for p in c.procs.values()), {k: p.returncode for k, p in c.procs.items()}
        assert c.store.latest("policy") is not None and c.store.latest("disc") is not None  # republished
        assert c.replay_info().double_consumed_total == 0
    finally:
        c.close()


def test_roles_stop_cleanly_when_redis_dies_with_them_and_name_redis_when_it_stays_down(tmp_path, own_redis):
    c = start_cluster(tmp_path, own_redis, sets=["cluster.redis_outage_seconds=2"])
    try:
        # as when their launcher is SIGKILLed: Redis and the roles get SIGTERM at about the same time, and a
        # role that is mid-iteration meets the dead Redis before it sees its stop flag
        own_redis.kill()
        time.sleep(0.5)
        for name in ("learner", "discriminator"):
            c.procs[name].send_signal(signal.SIGTERM)
        for name in ("learner", "discriminator"):
            assert wait_exit(c, name) == 0, c.log(name)[-2000:]
            assert "stopped" in c.log(name) and "internal error" not in c.log(name), c.log(name)[-2000:]
        assert (c.run_dir / "checkpoint.pt").exists() and (c.run_dir / "discriminator.pt").exists()
        # the actor was not asked to stop: once its retries are spent it stops with one line naming Redis
        assert wait_exit(c, "actor-0") == 2, c.log("actor-0")[-2000:]
        last = c.log("actor-0").strip().splitlines()[-1]
        assert last.startswith(f"error: Redis at {own_redis.url}: connection lost"), last
        assert "Traceback" not in c.log("actor-0")
        c.procs["replay"].send_signal(signal.SIGTERM)  # (the replay needs no Redis to serve or to stop)
        assert wait_exit(c, "replay") == 0 and "replay stopped" in c.log("replay")
    finally:
        c.close()
