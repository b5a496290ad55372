"""The actor's sender against a replay address nobody answers: real gRPC channels on loopback, no server."""

from __future__ import annotations

import time

from actor.sender import Sender
from amprl.config import Config
from tests.integration.cluster_procs import free_port


def test_a_sender_stopped_in_its_reconnect_backoff_ends_at_once_not_when_the_backoff_is_over():
    s = Sender(Config(), f"127.0.0.1:{free_port()}", "test-actor")
    try:
        deadline = time.monotonic() + 30
        while s.reconnects < 5 and time.monotonic() < deadline:  # 0.1 + 0.2 + 0.4 + 0.8 s, then a 1.6-s backoff
            time.sleep(0.02)
        assert s.reconnects >= 5, f"the sender reconnected {s.reconnects} times in 30 s"
        t0 = time.monotonic()
        s.stop()  # (joins the thread for at most 1 s)
        took = time.monotonic() - t0
    finally:
        s.stop()
    assert not s.thread.is_alive() and took < 0.5, took
    assert s.reconnects == 5, s.reconnects  # (none counted for the stop)
