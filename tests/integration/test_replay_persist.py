"""The replay's write-through to Redis: what it cannot write while Redis is away is kept and written with
the next call that gets through (actors bound their rollouts in flight by the consumed seq_nos)."""

from __future__ import annotations

import shutil
import subprocess
import time
import uuid

from amprl.config import Config
from tests.integration.cluster_procs import TINY, free_port


def redis_on(port: int, tmp) -> subprocess.Popen:
    p = subprocess.Popen([shutil.which("redis-server"), "--port", str(port), "--bind", "127.0.0.1", "--save", "",
                          "--appendonly", "no"], stdout=open(tmp / f"redis-{port}.log", "a"), stderr=subprocess.STDOUT)
    import redis

    for _ in range(100):
        try:
            redis.Redis(port=port).ping()
            return p
        except redis.exceptions.ConnectionError:
            time.sleep(0.05)
    raise AssertionError("redis-server did not start")


def test_counters_and_consumed_seq_nos_written_while_redis_was_away_arrive_with_the_next_call(tmp_path):
    from cluster.store import Store
    from replay.server import ReplayService

    port = free_port()
    r = redis_on(port, tmp_path)
    try:
        store = Store(f"redis://127.0.0.1:{port}/0", f"test-{uuid.uuid4().hex[:6]}")
        store.put_config(Config.load(None, TINY), str(tmp_path))
        service = ReplayService(Config.load(None, TINY), store)
        store.ride_out(0)  # (no retries: the outage is seen at once)
        r.kill()
        r.wait()
        service._persist(consumed_seq={"actor-a": 5}, consumed_transitions_total=128)  # Redis away: kept
        assert service.pending["consumed_seq"] == {"actor-a": 5}
        r = redis_on(port, tmp_path)  # back, empty (no persistence)
        service._persist(inserted_transitions_total=64)
        assert store.consumed_seq("actor-a") == 5
        counters = {k.decode(): int(v) for k, v in store.r.hgetall(store.key("replay", "counters")).items()}
        assert counters == {"consumed_transitions_total": 128, "inserted_transitions_total": 64}
        assert service.pending == {"last_seq": {}, "consumed_seq": {}, "counters": {}}
    finally:
        r.kill()
        r.wait()
