"""Redis: versioned weights (safetensors blobs), the run registry, actor heartbeats, counters.

Every key is under ``amprl:{run_id}:``. Weights of kind ``policy`` or ``disc``:

    weights:{kind}:latest        JSON {"incarnation", "updates", "key", "published_at", "meta"}
    weights:{kind}:{inc}:{upd}   safetensors bytes (expire after ``blob_ttl``; the latest is always there)
    channel weights:{kind}       the latest JSON, published on every new version

Nothing is pickled: blobs are safetensors (tensors + string metadata), everything else is JSON.
"""

from __future__ import annotations

import contextlib
import json
import logging
import socket
import time

import redis
import torch
from redis.backoff import ExponentialBackoff
from redis.retry import Retry
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from amprl.config import ClusterConfig, Config
from amprl.errors import AmprlError

log = logging.getLogger("amprl")
# What a Redis outage raises once the retries are spent (roles stop cleanly on it when asked to stop)
REDIS_DOWN = (redis.exceptions.ConnectionError, redis.exceptions.TimeoutError)
_BACKOFF_CAP_SECONDS = 1.0
# the learner's "mid-update" mark outlives a learner killed mid-update at most this long (a safety net:
# a restarted learner clears it at once, and readers ignore an older incarnation's mark)
BUSY_TTL_SECONDS = 120


class Store:
    def __init__(self, url: str, run_id: str, blob_ttl: float = 600.0):
        if not run_id or ":" in run_id:
            raise AmprlError(f"run id '{run_id}': must be non-empty and contain no ':'")
        self.url, self.run_id, self.blob_ttl = url, run_id, blob_ttl
        try:
            self.r = redis.Redis.from_url(url, socket_timeout=10, socket_connect_timeout=5, health_check_interval=30,
                                          retry=Retry(ExponentialBackoff(), 0), retry_on_error=list(REDIS_DOWN))
            self.r.ping()  # (no retries: a wrong URL is reported at once)
        except redis.exceptions.AuthenticationError:
            raise AmprlError(f"Redis at {redact(url)}: authentication failed (password in the URL?)") from None
        except (redis.exceptions.ConnectionError, ValueError) as e:
            raise AmprlError(f"Redis at {redact(url)}: cannot connect ({e})") from None
        self.prefix = f"amprl:{run_id}:"
        self.ride_out(ClusterConfig.model_fields["redis_outage_seconds"].default)

    def ride_out(self, outage_seconds: float) -> None:
        """Retry every call through a Redis outage (a restart) of about this long before raising."""
        # a refused connection fails at once, so ~one retry per backoff cap covers one second of outage
        self.r.set_retry(Retry(ExponentialBackoff(cap=_BACKOFF_CAP_SECONDS, base=0.05),
                               retries=int(outage_seconds / _BACKOFF_CAP_SECONDS) + 4 if outage_seconds > 0 else 0))

    def lost(self, e: Exception) -> AmprlError:
        """The one-line error a role stops with when Redis stays unreachable past its retries."""
        return AmprlError(f"Redis at {redact(self.url)}: connection lost and not back after the retries ({e})")

    @contextlib.contextmanager
    def outage_ends(self, stop):
        """Around a role's main loop: a Redis outage past the retries ends the block quietly when the role
        was asked to stop (``stop`` set: Redis may go down first), else with :meth:`lost`'s one line."""
        try:
            yield
        except REDIS_DOWN as e:
            if not stop.is_set():
                raise self.lost(e) from None

    def key(self, *parts) -> str:
        return self.prefix + ":".join(str(p) for p in parts)

    # ------------------------------------------------------------------------------- weights
    def publish(self, kind: str, version: tuple[int, int], state: dict[str, torch.Tensor], meta: dict | None = None) -> dict:
        tensors = {k: v.detach().cpu().contiguous().clone() for k, v in state.items()}
        blob = st_save(tensors, metadata={"incarnation": str(version[0]), "updates": str(version[1])})
        head = {"incarnation": int(version[0]), "updates": int(version[1]), "key": self.key("weights", kind, *version),
                "published_at": time.time(), "bytes": len(blob), "meta": meta or {}}
        p = self.r.pipeline(transaction=True)
        p.set(head["key"], blob, px=int(self.blob_ttl * 1000))
        p.set(self.key("weights", kind, "latest"), json.dumps(head))
        p.publish(self.key("weights", kind), json.dumps(head))
        p.execute()
        return head

    def latest(self, kind: str) -> dict | None:
        raw = self.r.get(self.key("weights", kind, "latest"))
        return json.loads(raw) if raw else None

    def fetch(self, head: dict) -> dict[str, torch.Tensor] | None:
        blob = self.r.get(head["key"])
        return None if blob is None else st_load(blob)

    def fetch_version(self, kind: str, incarnation: int, updates: int) -> dict[str, torch.Tensor] | None:
        blob = self.r.get(self.key("weights", kind, incarnation, updates))
        return None if blob is None else st_load(blob)

    def latest_weights(self, kind: str) -> tuple[dict, dict[str, torch.Tensor]] | None:
        """(head, state dict) of the newest version, or None when none is published yet."""
        for _ in range(3):  # a newer version may replace the blob between the two reads
            head = self.latest(kind)
            if head is None:
                return None
            state = self.fetch(head)
            if state is not None:
                return head, state
        return None

    def subscribe(self, kind: str):
        ps = self.r.pubsub(ignore_subscribe_messages=True)
        ps.subscribe(self.key("weights", kind))
        return ps

    # ------------------------------------------------------------------------------- run config
    def put_config(self, cfg: Config, run_dir: str) -> None:
        self.r.set(self.key("config"), json.dumps({"config": cfg.model_dump(mode="json"), "run_dir": str(run_dir)}))

    def get_config(self, timeout: float = 0.0) -> tuple[Config, str]:
        deadline = time.monotonic() + timeout
        said = False
        while True:
            raw = self.r.get(self.key("config"))
            if raw:
                d = json.loads(raw)
                return Config.model_validate(d["config"]), d["run_dir"]
            if time.monotonic() >= deadline:
                raise AmprlError(f"run '{self.run_id}': no config in Redis at {redact(self.url)} (is its learner up?)")
            if not said:
                said = True
                log.warning("run %s: no config in Redis at %s yet; waiting up to %.0f s for its learner to put it there",
                            self.run_id, redact(self.url), timeout)
            time.sleep(0.2)

    # ------------------------------------------------------------------------------- registry, status
    def register(self, role: str, address: str | None, **info) -> None:
        self.r.hset(self.key("roles"), role, json.dumps({"address": address, "host": socket.gethostname(),
                                                         "started": time.time(), **info}))

    def roles(self) -> dict[str, dict]:
        return {k.decode(): json.loads(v) for k, v in self.r.hgetall(self.key("roles")).items()}

    def set_status(self, role: str, status: dict) -> None:
        self.r.set(self.key("status", role), json.dumps({**status, "time": time.time()}))

    def status(self, role: str) -> dict | None:
        raw = self.r.get(self.key("status", role))
        return json.loads(raw) if raw else None

    def heartbeat(self, actor_id: str, ttl: float, **info) -> None:
        self.r.set(self.key("actors", actor_id), json.dumps({**info, "time": time.time()}), px=int(ttl * 1000))

    def live_actors(self) -> dict[str, dict]:
        keys = list(self.r.scan_iter(match=self.key("actors", "*"), count=1000))
        vals = self.r.mget(keys) if keys else []
        return {k.decode().rsplit(":", 1)[-1]: json.loads(v) for k, v in zip(keys, vals) if v}

    def set_learner_busy(self, incarnation: int | None) -> None:
        """While set, learner ``incarnation`` is updating on a batch it took: its next policy version is
        coming. ``None`` clears it. A learner clears it on every exit path it lives through and at
        start-up; readers ignore a mark of an incarnation other than the newest policy's (one that died
        by kill -9 mid-update), and the TTL bounds it even then."""
        if incarnation is None:
            self.r.delete(self.key("learner", "busy"))
        else:
            self.r.set(self.key("learner", "busy"), str(int(incarnation)), ex=BUSY_TTL_SECONDS)

    def learner_busy(self) -> int | None:
        """The incarnation of the learner that is mid-update, or None."""
        raw = self.r.get(self.key("learner", "busy"))
        return int(raw) if raw is not None else None

    # ------------------------------------------------------------------------------- supervisors
    def count_restart(self, role: str, reason: str) -> int:
        """A supervisor restarted ``role``: count it (``cluster status`` shows it); the new count."""
        p = self.r.pipeline(transaction=True)
        p.hincrby(self.key("restarts"), role, 1)
        p.hset(self.key("restarts", "last"), role, json.dumps({"reason": reason, "time": time.time()}))
        return int(p.execute()[0])

    def restarts(self) -> dict[str, dict]:
        counts = {k.decode(): int(v) for k, v in self.r.hgetall(self.key("restarts")).items()}
        last = {k.decode(): json.loads(v) for k, v in self.r.hgetall(self.key("restarts", "last")).items()}
        return {role: {"count": n, **last.get(role, {})} for role, n in counts.items()}

    def consumed_seq(self, actor_id: str) -> int:
        """The highest seq_no of ``actor_id`` whose segments the learner has taken from the replay."""
        raw = self.r.hget(self.key("replay", "consumed_seq"), actor_id)
        return int(raw) if raw else 0

    def clear_run(self) -> int:
        keys = list(self.r.scan_iter(match=self.prefix + "*", count=1000))
        return self.r.delete(*keys) if keys else 0


def redact(url: str) -> str:
    """The URL without its password, for messages."""
    if "@" in url and "//" in url:
        scheme, rest = url.split("//", 1)
        return f"{scheme}//***@{rest.split('@', 1)[1]}"
    return url
