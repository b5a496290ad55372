"""How the roles wait: every retry loop says what it waits for (rate-limited), and every wait on a
gRPC call ends when the role is asked to stop.

* :class:`WaitLog` — one log line per ``every`` seconds of waiting for the same thing (the first at
  once), with how long it has been waiting and how many tries failed; a line when the wait ends.
* :func:`call` — a unary gRPC call with the documented deadline (``cluster.sample_timeout_seconds``)
  that returns ``None`` at once when ``stop`` is set, instead of holding a SIGTERM for the deadline.
* Structured errors: the replay names the ``seq_no`` of a message it rejects in the trailing
  metadata key :data:`REJECTED_SEQ_KEY`; :func:`rejected_seq` reads it back (never from the text).
"""

from __future__ import annotations

import logging
import threading
import time

import grpc

log = logging.getLogger("amprl")
REJECTED_SEQ_KEY = "amprl-rejected-seq-no"


class WaitLog:
    """Rate-limited "still waiting" lines for one retry loop."""

    def __init__(self, what: str, every: float = 30.0, logger: logging.Logger = log):
        self.what, self.every, self.log = what, every, logger
        self.since: float | None = None
        self.last = 0.0
        self.tries = 0

    def waiting(self, reason: str) -> None:
        now = time.monotonic()
        if self.since is None:
            self.since, self.last, self.tries = now, now, 1
            self.log.warning("%s: waiting (%s)", self.what, reason)
            return
        self.tries += 1
        if now - self.last >= self.every:
            self.last = now
            self.log.warning("%s: still waiting after %.0f s, %d tries (%s)", self.what, now - self.since, self.tries,
                             reason)

    def done(self) -> None:
        if self.since is not None:
            self.log.info("%s: done waiting after %.1f s", self.what, time.monotonic() - self.since)
        self.since = None


def call(method, request, timeout: float, stop: threading.Event | None, poll: float = 0.1):
    """``method(request)`` with deadline ``timeout``; ``None`` (the call cancelled) as soon as ``stop`` is set.
    Raises the call's ``grpc.RpcError`` otherwise."""
    if stop is None:
        return method(request, timeout=timeout)
    fut = method.future(request, timeout=timeout)
    while True:
        try:
            return fut.result(timeout=poll)
        except grpc.FutureTimeoutError:
            if stop.is_set():
                fut.cancel()
                return None


def rejected_seq(err: grpc.RpcError) -> int | None:
    """The ``seq_no`` the replay named in the trailing metadata of a rejection (None when absent)."""
    for key, value in err.trailing_metadata() or ():
        if key == REJECTED_SEQ_KEY:
            try:
                return int(value)
            except ValueError:
                return None
    return None


TLS_FAILURE_MARKERS = ("handshake", "ssl_error", "certificate_verify_failed", "tls", "ssl routines")


def refusal(err: grpc.RpcError) -> str | None:
    """Why a server refused us for good (wrong token, a TLS handshake that failed), or None for errors
    worth retrying. gRPC reports a failed handshake as UNAVAILABLE with the TLS library's text: that
    text is the only place the reason exists, so it is read here (and only here)."""
    code = err.code()
    if code == grpc.StatusCode.UNAUTHENTICATED:
        return f"the token was refused ({err.details()})"
    if code == grpc.StatusCode.PERMISSION_DENIED:
        return f"permission denied ({err.details()})"
    details = (err.details() or "").lower()
    if code == grpc.StatusCode.UNAVAILABLE and any(m in details for m in TLS_FAILURE_MARKERS):
        return f"the TLS handshake failed ({err.details()})"
    return None
