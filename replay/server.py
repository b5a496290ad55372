"""The replay service: gRPC ``Replay`` over :class:`replay.tables.ReplayTables`.

Insert is a bidirectional stream per actor: each ``InsertRequest`` carries a per-actor ``seq_no``;
a resent one (``seq_no`` already stored) is dropped and acknowledged, not stored twice. Acks are
cumulative (``acked_through``) and batched: the server answers when the actor asks (``flush``) or
after ``insert_window`` messages; ``credits`` is how many more the actor may send. A malformed
message ends the stream with INVALID_ARGUMENT naming the ``seq_no`` and the reason (counted); the
server keeps serving. What the replay holds is counted in Redis, so a replay that restarts after a
crash reports what its predecessor held (acked, never consumed) as lost.
"""

from __future__ import annotations

import logging
import os
import signal
import threading

import grpc
import numpy as np
import redis
from google.protobuf.message import DecodeError

from amprl import seeds
from amprl.algo.amp import disc_samples_per_insert, disc_samples_per_round, feature_replay, iteration_samples
from amprl.builder import model_dims
from amprl.character import load_character
from amprl.config import Config
from amprl.telemetry import Telemetry
from amprl.v1 import amprl_pb2 as pb
from amprl.v1 import amprl_pb2_grpc as pb_grpc
from cluster.rpc import Server
from cluster.store import Store
from cluster.waiting import REJECTED_SEQ_KEY, WaitLog
from cluster.wire import (WireError, sample_ppo_response_bytes, segment_from_proto, split_insert, tensor_to_proto,
                          version_proto, version_tuple)
from replay.tables import QueuedSegment, ReplayTables

log = logging.getLogger("amprl")
COUNTER_FIELDS = ("inserted_segments_total", "inserted_transitions_total", "consumed_segments_total",
                  "consumed_transitions_total", "stale_dropped_segments_total", "stale_dropped_transitions_total",
                  "duplicate_messages_total", "invalid_messages_total", "amp_samples_total", "double_consumed_total",
                  "amp_rounds_ahead_total", "amp_ahead_transitions_total")


def _empty_pending() -> dict:
    return {"last_seq": {}, "consumed_seq": {}, "counters": {}}


class ReplayService(pb_grpc.ReplayServicer):
    def __init__(self, cfg: Config, store: Store):
        self.cfg, self.store = cfg, store
        self.dims = model_dims(cfg, load_character(cfg.character.name))
        self.steps = cfg.train.steps_per_iteration
        self.tables = ReplayTables(
            capacity_transitions=cfg.cluster.queue_capacity_batches * iteration_samples(cfg),
            amp=feature_replay(cfg, self.dims.amp_obs_dim), samples_per_insert=disc_samples_per_insert(cfg),
            round_size=disc_samples_per_round(cfg), rounds_behind=cfg.cluster.amp_rounds_behind,
            seed=seeds.stream(cfg.train.seed, seeds.REPLAY), amp_recent_fraction=cfg.amp.current_batch_fraction)
        self.last_seq: dict[str, int] = {k.decode(): int(v) for k, v in store.r.hgetall(store.key("replay", "last_seq")).items()}
        self.streams = 0
        self.lock = threading.Lock()
        self.persist_lock = threading.Lock()
        self.pending = _empty_pending()  # what _persist has not yet written to Redis
        self.redis_wait = WaitLog("replay: Redis")
        self.incarnation = int(store.r.incr(store.key("replay", "incarnation"))) - 1
        self.lost_transitions = self._account_previous()

    # ------------------------------------------------------------------------------ bookkeeping in Redis
    def _account_previous(self) -> int:
        """What a previous replay of this run held when it stopped (acked, never consumed): lost."""
        key = self.store.key("replay", "counters")
        prev = {k.decode(): int(v) for k, v in self.store.r.hgetall(key).items()}
        held = prev.get("inserted_transitions_total", 0) - prev.get("consumed_transitions_total", 0) - prev.get(
            "stale_dropped_transitions_total", 0)
        lost = max(0, held) + prev.get("lost_transitions_total", 0)
        if held > 0:
            log.warning("replay: the previous replay of this run (incarnation %d) stopped holding %d acked transitions "
                        "that were never consumed: counted as lost", self.incarnation - 1, held)
        self.store.r.delete(key)
        self.store.r.hset(key, "lost_transitions_total", lost)
        if self.last_seq:  # what the previous replay held is gone: taken, as far as each actor's lag budget goes
            self.store.r.hset(self.store.key("replay", "consumed_seq"), mapping=self.last_seq)
        return lost

    def _persist(self, last_seq: tuple[str, int] | None = None, consumed_seq: dict | None = None, **incr) -> None:
        """Write-through of the counters (and an actor's last stored seq_no) to Redis. Redis being away
        does not stop the replay: it serves from memory, says so in its log (rate-limited), and writes
        what it could not write with the next call that gets through (actors bound their rollouts in
        flight by ``consumed_seq``: a lost write would stall them on their lag budget)."""
        with self.persist_lock:
            p = self.pending
            if last_seq is not None:
                p["last_seq"][last_seq[0]] = last_seq[1]
            p["consumed_seq"].update(consumed_seq or {})
            for k, v in incr.items():
                if v:
                    p["counters"][k] = p["counters"].get(k, 0) + int(v)
            try:
                pipe = self.store.r.pipeline(transaction=True)
                if p["last_seq"]:
                    pipe.hset(self.store.key("replay", "last_seq"), mapping=p["last_seq"])
                if p["consumed_seq"]:
                    pipe.hset(self.store.key("replay", "consumed_seq"), mapping=p["consumed_seq"])
                for k, v in p["counters"].items():
                    pipe.hincrby(self.store.key("replay", "counters"), k, v)
                pipe.execute()
            except redis.exceptions.RedisError as e:
                self.redis_wait.waiting(f"cannot record counters and consumed seq_nos in Redis ({e}); kept to "
                                        "write with the next call")
                return
            self.redis_wait.done()
            self.pending = _empty_pending()

    # ------------------------------------------------------------------------------ RPCs
    def Insert(self, request_iterator, context):
        with self.lock:
            self.streams += 1
        window = self.cfg.cluster.insert_window
        pending = 0
        actor = None
        try:
            for req, raw_segments in request_iterator:  # (split_insert: the segments' bytes as received)
                actor = req.actor_id
                if not actor or len(actor) > 200:
                    self._invalid(context, req.seq_no, "actor_id must be 1–200 characters")
                if req.seq_no < 1:
                    self._invalid(context, req.seq_no, "seq_no must be >= 1")
                last = self.last_seq.get(actor, 0)
                if req.seq_no <= last:
                    self.tables.count("duplicate_messages_total")
                    self._persist(duplicate_messages_total=1)
                else:
                    try:  # validated here, once (the learner only checks shapes); kept as received
                        views = [segment_from_proto(pb.Segment.FromString(b), self.dims, self.steps, copy=False,
                                                    need_obs=False) for b in raw_segments]
                    except WireError as e:
                        self._invalid(context, req.seq_no, str(e))
                    except DecodeError as e:
                        self._invalid(context, req.seq_no, f"a segment is not a valid Segment message ({e})")
                    if not views:
                        self._invalid(context, req.seq_no, "a message needs at least one segment")
                    if any(v.actor_id != actor for v in views):
                        self._invalid(context, req.seq_no, "segment actor_id differs from the message's")
                    segs = [QueuedSegment(b, v.steps, v.policy_version, v.actor_id, v.env_index)
                            for b, v in zip(raw_segments, views)]
                    amp_obs = np.concatenate([v.amp_obs for v in views])
                    del views
                    if not self.tables.insert(segs, amp_obs, req.seq_no):
                        context.abort(grpc.StatusCode.UNAVAILABLE, "replay is shutting down")
                    self.last_seq[actor] = req.seq_no
                    self._persist(last_seq=(actor, req.seq_no), inserted_transitions_total=len(amp_obs),
                                  inserted_segments_total=len(segs))
                pending += 1
                if req.flush or pending >= window:
                    pending = 0
                    yield pb.InsertResponse(acked_through=self.last_seq.get(actor, 0), credits=window,
                                            duplicates_dropped=self.tables.c["duplicate_messages_total"])
        finally:
            with self.lock:
                self.streams -= 1

    def _invalid(self, context, seq_no: int, reason: str):
        self.tables.count("invalid_messages_total")
        self._persist(invalid_messages_total=1)
        n = self.tables.c["invalid_messages_total"]
        if n <= 10 or n % 1000 == 0:  # not one line per message under a flood
            log.warning("replay: rejected message seq_no %d (%d rejected so far): %s", seq_no, n, reason)
        context.set_trailing_metadata(((REJECTED_SEQ_KEY, str(seq_no)),))  # the actor reads the seq_no from here
        context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"seq_no {seq_no}: {reason}")

    def SamplePPO(self, request, context):
        if request.min_transitions < 1:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, "min_transitions must be >= 1")
        timeout = context.time_remaining() or self.cfg.cluster.sample_timeout_seconds
        before = self.tables.c["stale_dropped_transitions_total"]
        got = self.tables.sample_ppo(request.min_transitions, version_tuple(request.learner_version),
                                     request.max_policy_lag, max(0.0, timeout - 0.05))
        stale_tr = self.tables.c["stale_dropped_transitions_total"] - before
        if got is None:
            self._persist(stale_dropped_transitions_total=stale_tr)
            context.abort(grpc.StatusCode.DEADLINE_EXCEEDED, f"fewer than {request.min_transitions} fresh transitions "
                          f"arrived in time ({self.tables.queue_transitions} queued)")
        segs, dropped = got
        with self.tables.cond:
            taken = dict(self.tables.taken_seq)
        self._persist(consumed_seq=taken, consumed_transitions_total=sum(s.steps for s in segs),
                      consumed_segments_total=len(segs), stale_dropped_transitions_total=stale_tr)
        return sample_ppo_response_bytes([s.data for s in segs], dropped)  # see add_to_server

    def SampleAMP(self, request, context):
        if not 1 <= request.num_samples <= 1_000_000:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, "num_samples must be in 1..1000000")
        timeout = context.time_remaining() or self.cfg.cluster.sample_timeout_seconds
        got = self.tables.sample_amp(request.num_samples, max(0.0, timeout - 0.05))
        if got is None:
            context.abort(grpc.StatusCode.DEADLINE_EXCEEDED, "the rate limiter holds the discriminator to the "
                          "sample-to-insert ratio: not enough new policy transitions yet")
        x, ahead = got
        return pb.SampleAMPResponse(amp_obs=tensor_to_proto(x), ahead_transitions=ahead)

    def Info(self, request, context):
        t, c = self.tables, self.tables.c
        ins, con = t.rates()
        return pb.InfoResponse(
            queue_segments=len(t.queue), queue_transitions=t.queue_transitions, queue_capacity_transitions=t.capacity,
            amp_table_size=t.amp.size, **{k: int(c[k]) for k in COUNTER_FIELDS if k != "stale_dropped_transitions_total"},
            lost_transitions_total=self.lost_transitions, insert_blocked_seconds_total=t.blocked["insert"],
            sample_blocked_seconds_total=t.blocked["sample"], inserted_transitions_per_second=ins,
            consumed_transitions_per_second=con, learner_version=version_proto(t.learner_version),
            mean_consumed_policy_lag=t.lag_sum / max(t.lag_n, 1), connected_actors=self.streams,
            incarnation=self.incarnation)


def add_to_server(service: ReplayService, server: grpc.Server) -> None:
    """Register the Replay service. As the generated ``add_ReplayServicer_to_server``, except that
    SamplePPO returns its response already encoded (the segments' bytes as they were received,
    :func:`cluster.wire.sample_ppo_response_bytes`), so its serializer passes bytes through."""
    handlers = {
        "Insert": grpc.stream_stream_rpc_method_handler(service.Insert, request_deserializer=split_insert,
                                                        response_serializer=pb.InsertResponse.SerializeToString),
        "SamplePPO": grpc.unary_unary_rpc_method_handler(service.SamplePPO,
                                                         request_deserializer=pb.SamplePPORequest.FromString,
                                                         response_serializer=bytes),
        "SampleAMP": grpc.unary_unary_rpc_method_handler(service.SampleAMP,
                                                         request_deserializer=pb.SampleAMPRequest.FromString,
                                                         response_serializer=pb.SampleAMPResponse.SerializeToString),
        "Info": grpc.unary_unary_rpc_method_handler(service.Info, request_deserializer=pb.InfoRequest.FromString,
                                                    response_serializer=pb.InfoResponse.SerializeToString),
    }
    server.add_generic_rpc_handlers((grpc.method_handlers_generic_handler("amprl.v1.Replay", handlers),))
    server.add_registered_method_handlers("amprl.v1.Replay", handlers)


def telemetry_series(service: ReplayService):
    """The replay's metrics, read from its tables at scrape time (one set of counters, not two)."""
    t, c = service.tables, service.tables.c
    for key in COUNTER_FIELDS:
        name = "amprl_replay_" + ("sampled_" + key.removeprefix("consumed_") if key.startswith("consumed_") else key)
        yield name, float(c[key]), {}
    yield "amprl_replay_lost_transitions_total", float(service.lost_transitions), {}
    for op in ("insert", "sample"):
        yield "amprl_replay_blocked_seconds_total", float(t.blocked[op]), {"op": op}
    yield "amprl_replay_queue_transitions", float(t.queue_transitions), {}
    yield "amprl_replay_queue_capacity_transitions", float(t.capacity), {}
    yield "amprl_replay_amp_table_transitions", float(t.amp.size), {}
    yield "amprl_replay_connected_streams", float(service.streams), {}


def serve(cfg: Config, store: Store, port: int | None = None, metrics_port: int | None = None,
          host: str | None = None) -> None:
    """Run the replay until SIGTERM / SIGINT."""
    service = ReplayService(cfg, store)
    tm = Telemetry("replay", store.run_id)
    tm.add_collector(lambda: telemetry_series(service))
    metrics = tm.serve(metrics_port, host or cfg.cluster.host) if metrics_port is not None else None
    server = Server(cfg.cluster, cfg.cluster.replay_port if port is None else port, max_workers=cfg.cluster.actors + 16,
                    host=host, telemetry=tm)
    add_to_server(service, server.grpc)
    server.start(["amprl.v1.Replay"])
    store.register("replay", server.address, pid=os.getpid(), incarnation=service.incarnation, metrics=metrics)
    print(f"replay serving on {server.address} (run {store.run_id}, incarnation {service.incarnation})", flush=True)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    stop.wait()
    service.tables.close()
    server.stop()
    print("replay stopped", flush=True)
