"""The actor's sending side: one Insert stream to the replay, at-least-once delivery with the original
``seq_no`` on every resend (the replay stores each message once), a window of unacknowledged messages,
reconnects with exponential backoff; a replay that refuses the token or the TLS handshake is not retried."""

from __future__ import annotations

import collections
import logging
import threading
import time

import grpc

from amprl.config import Config
from amprl.errors import AmprlError
from amprl.v1 import amprl_pb2 as pb
from amprl.v1 import amprl_pb2_grpc as pb_grpc
from cluster.rpc import channel
from cluster.waiting import WaitLog, refusal, rejected_seq

log = logging.getLogger("amprl")


class Sender:
    """Keeps an Insert stream to the replay; messages are delivered at least once, stored once."""

    def __init__(self, cfg: Config, address: str, actor_id: str):
        self.cfg, self.address, self.actor_id = cfg, address, actor_id
        self.window = cfg.cluster.insert_window
        self.cond = threading.Condition()
        self.outbox: collections.deque[pb.InsertRequest] = collections.deque()  # not yet sent on this stream
        self.unacked: collections.OrderedDict[int, pb.InsertRequest] = collections.OrderedDict()
        self.next_seq = 1
        self.stopped = False
        self.rejected = 0
        self.reconnects = 0
        self.acked = 0
        self.sent = 0  # messages written to a stream, resends included
        self.resent = 0
        self.transitions: dict[int, int] = {}  # seq_no → transitions, for the count of what a stop drops
        self.fatal: str | None = None  # why the replay refused us for good (token, TLS): not retried
        self.errors = 0  # unexpected errors in the sender thread (each logged; the stream is rebuilt)
        self.call = None
        self.thread = threading.Thread(target=self._run, name="sender", daemon=True)
        self.thread.start()

    def send(self, segments: list[pb.Segment], transitions: int = 0) -> int:
        """Queue one message; blocks while the window and a small outbox are full. Returns its seq_no.
        Raises AmprlError when the replay has refused this actor for good."""
        with self.cond:
            while len(self.unacked) >= self.window + 2 and not self.stopped and self.fatal is None:
                self.cond.wait(0.25)
            if self.fatal is not None:
                raise AmprlError(self.fatal)
            req = pb.InsertRequest(actor_id=self.actor_id, seq_no=self.next_seq, segments=segments)
            self.next_seq += 1
            self.unacked[req.seq_no] = req
            self.transitions[req.seq_no] = transitions
            self.outbox.append(req)
            self.cond.notify_all()
            return req.seq_no

    def _requests(self, alive: threading.Event):
        while alive.is_set():
            with self.cond:
                in_flight = lambda: len(self.unacked) - len(self.outbox)  # noqa: E731  sent, not yet acked
                while alive.is_set() and (not self.outbox or in_flight() >= self.window):
                    self.cond.wait(0.25)
                if not alive.is_set():
                    return
                req = self.outbox.popleft()
                req.flush = in_flight() >= self.window or not self.outbox
                self.sent += 1
            yield req

    def _ack(self, through: int) -> None:
        with self.cond:
            for s in [s for s in self.unacked if s <= through]:
                del self.unacked[s]
                self.transitions.pop(s, None)
                self.acked += 1
            self.cond.notify_all()

    def _run(self) -> None:
        backoff = 0.1
        wait = WaitLog(f"actor {self.actor_id}: stream to the replay at {self.address}")
        while not self.stopped:
            alive = threading.Event()
            alive.set()
            chan = None
            try:
                chan = channel(self.cfg.cluster, self.address)
                stub = pb_grpc.ReplayStub(chan)
                with self.cond:  # (re)send everything unacknowledged, in order, with the same seq_no
                    self.resent += len(self.unacked) - len(self.outbox)  # those already sent once
                    self.outbox = collections.deque(self.unacked.values())
                self.call = stub.Insert(self._requests(alive))
                for resp in self.call:
                    if resp.credits > 0:  # the replay sets the window (cluster.insert_window of the run)
                        self.window = resp.credits
                    self._ack(resp.acked_through)
                    backoff = 0.1
                    wait.done()
            except grpc.RpcError as e:
                if self.stopped:
                    break
                why = refusal(e)
                if why is not None:
                    self._fail(f"replay at {self.address}: {why}")
                    break
                if e.code() == grpc.StatusCode.INVALID_ARGUMENT:
                    self._reject(rejected_seq(e), e.details())
                else:
                    wait.waiting(f"{e.code().name}: {e.details()}; reconnecting every {backoff:.1f}-5 s")
            except AmprlError as e:  # the channel cannot be built (a TLS file unreadable): not worth retrying
                self._fail(str(e))
                break
            except Exception:  # a bug: logged, counted, and the stream rebuilt (send() must never hang on a dead thread)
                self.errors += 1
                log.exception("actor %s: unexpected error in the sender (%d so far); rebuilding the stream",
                              self.actor_id, self.errors)
            finally:
                alive.clear()
                if chan is not None:
                    chan.close()  # one channel per stream: a reconnect does not leave the old one open
            if self.stopped:
                break
            self.reconnects += 1
            with self.cond:  # the backoff, cut short by stop()
                if self.cond.wait_for(lambda: self.stopped, backoff):
                    break
            backoff = min(backoff * 2, 5.0)

    def _reject(self, seq: int | None, details: str) -> None:
        with self.cond:
            if seq in self.unacked:
                del self.unacked[seq]
                self.transitions.pop(seq, None)
        self.rejected += 1
        log.error("actor %s: replay rejected message %s: %s (dropped)", self.actor_id, seq, details)

    def _fail(self, why: str) -> None:
        with self.cond:
            self.fatal = why
            self.cond.notify_all()

    def flush(self, seconds: float) -> tuple[int, int]:
        """Wait up to ``seconds`` for what is unacknowledged; then (messages, transitions) still unacknowledged."""
        deadline = time.monotonic() + seconds
        with self.cond:
            while self.unacked and self.fatal is None and time.monotonic() < deadline:
                self.cond.wait(max(0.0, min(0.05, deadline - time.monotonic())))
            return len(self.unacked), sum(self.transitions.get(s, 0) for s in self.unacked)

    def stop(self) -> None:
        with self.cond:
            self.stopped = True
            self.cond.notify_all()
        call = self.call
        if call is not None:
            call.cancel()
        self.thread.join(timeout=1.0)


def pack(segments: list[pb.Segment], target_bytes: int) -> list[list[pb.Segment]]:
    """Group segments into messages of about ``target_bytes`` each (at least one segment per message)."""
    out, cur, size = [], [], 0
    for s in segments:
        n = s.ByteSize()
        if cur and size + n > target_bytes:
            out.append(cur)
            cur, size = [], 0
        cur.append(s)
        size += n
    if cur:
        out.append(cur)
    return out
