"""The actor: stateless and disposable. It runs a CharacterEnv of N envs with the newest policy from
Redis and streams (s, s') segments to the replay.

* A fresh actor id at every start; the run's config comes from Redis (the learner put it there).
* Weights: the latest-version pointer and blob in Redis, woken by pub/sub, polled as a fallback.
* Lag budget (:class:`amprl.algo.lag.LagBudget`, pure and unit-tested): a new rollout starts only when
  the lag it will have when the learner takes it is at most ``cluster.max_policy_lag`` (with lag 0 it
  is strictly on-policy), with the two exceptions that keep a run from stalling (a starving batch, a
  rollout lost with a replay restart).
* Sending: a background thread keeps one Insert stream open, at most ``insert_window`` messages
  unacknowledged; on any failure it reconnects with exponential backoff and resends the
  unacknowledged messages with their original ``seq_no`` (the replay drops what it already has).
* Heartbeat: a key with a TTL in Redis, refreshed every ``heartbeat_seconds``.
* Identity: without ``--seed`` the env and action seeds derive from the actor id (host, pid and a
  random part), so replicas started alike (compose ``--scale``, a k8s Deployment) never send the same
  stream; a fixed ``--seed`` reproduces one.
* Stopping: SIGTERM / SIGINT end the actor in any state (streaming, reconnecting, waiting for a
  version, replay or Redis gone): the signal leaves whatever the main thread waits on, the sender
  gets ``flush_seconds`` to have what it holds acknowledged, and what is still unacknowledged is
  dropped and counted in the last line. A replay that refuses the token or the TLS handshake is not
  retried: the actor exits with one line naming the replay and the reason (exit code 2).
"""

from __future__ import annotations

import collections
import logging
import os
import signal
import socket
import threading
import time
import uuid

import grpc
import torch

from amprl import seeds
from amprl.algo.lag import Decision, LagBudget
from amprl.seeds import identity_seed
from amprl.algo.rollout import collect_device_rollout, collect_rollout
from amprl.algo.style_termination import StyleTermination
from amprl.env.curriculum import apply_time_limit
from amprl.builder import build_env, build_models, model_dims
from amprl.nn.precision import describe_precision, set_precision
from amprl.env.device_loop import make_device_loop
from amprl.config import Config
from amprl.telemetry import Telemetry
from amprl.v1 import amprl_pb2 as pb
from amprl.v1 import amprl_pb2_grpc as pb_grpc
from cluster.rpc import channel
from amprl.errors import AmprlError
from cluster.store import REDIS_DOWN, Store
from cluster.waiting import WaitLog, refusal, rejected_seq
from cluster.wire import rollout_segments, segment_to_proto

log = logging.getLogger("amprl")
FLUSH_SECONDS = 2.0  # at a stop, how long the sender may still deliver what it holds (exit within 5 s)


class Stopping(BaseException):
    """Raised in the main thread by SIGTERM / SIGINT: leaves whatever the actor was waiting on."""


class StopSignals:
    """SIGTERM / SIGINT set ``event``; the first one also raises :class:`Stopping` in the main thread
    (while ``armed``), so no wait — a Redis retry, a full send window, a config not yet in Redis —
    holds the stop. Disarmed for the clean-up, which is bounded by itself."""

    def __init__(self):
        self.event = threading.Event()
        self.armed = True

    def install(self) -> "StopSignals":
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._on_signal)
        return self

    def _on_signal(self, signum, _frame) -> None:
        self.event.set()
        if self.armed:
            self.armed = False
            raise Stopping(signal.Signals(signum).name)


def new_actor_id() -> str:
    return f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:6]}"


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
            try:
                stub = pb_grpc.ReplayStub(channel(self.cfg.cluster, self.address))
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
            if self.stopped:
                break
            self.reconnects += 1
            time.sleep(backoff)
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


class DiscFollower:
    """An actor's copy of the discriminator for style termination (``amp.style_termination_reward``): the
    newest version published in Redis, read before each rollout (the learner scores with one at most a
    round older; before any is published, the initial D every driver starts from)."""

    def __init__(self, store: Store, disc, cfg: Config, num_envs: int):
        self.store, self.disc, self.version = store, disc, None
        self.terminator = StyleTermination(disc, cfg.amp, num_envs)

    def refresh(self) -> None:
        head = self.store.latest("disc")
        if head is None or (head["incarnation"], head["updates"]) == self.version:
            return
        got = self.store.latest_weights("disc")
        if got is not None:
            head, state = got
            self.disc.load_state_dict(state)
            self.version = (head["incarnation"], head["updates"])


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


def serve(store: Store, replay_address: str, num_envs: int | None = None, seed: int | None = None,
          max_rollouts: int | None = None, cfg: Config | None = None, telemetry: Telemetry | None = None,
          stops: StopSignals | None = None) -> None:
    """Collect and stream until SIGTERM / SIGINT (or ``max_rollouts``); ``cfg``: the run's (from Redis).
    ``stops``: signal handlers already installed by the caller (else installed here)."""
    stops = stops or StopSignals().install()
    try:
        _serve(store, replay_address, num_envs, seed, max_rollouts, cfg, telemetry, stops)
    except Stopping as e:
        print(f"actor stopped by {e} while starting", flush=True)


def _serve(store, replay_address, num_envs, seed, max_rollouts, cfg, telemetry, stops) -> None:
    cfg = cfg or store.get_config(timeout=120.0)[0]
    c = cfg.cluster
    store.ride_out(c.redis_outage_seconds)
    actor_id = new_actor_id()
    n = num_envs or c.actor_num_envs or max(1, cfg.env.num_envs // c.actors)
    seed = identity_seed(actor_id, cfg.train.seed) if seed is None else seed
    torch.set_num_threads(1)
    torch.manual_seed(cfg.train.seed)
    env = build_env(cfg, seed=seed, num_envs=n)
    policy, _, disc = build_models(cfg, model_dims(cfg, env.character), env.motion_lib)
    follower = DiscFollower(store, disc, cfg, n) if cfg.amp.style_termination_reward is not None else None
    # a Warp actor on a GPU runs its policy there and the env's whole step too (env.warp_loop, amprl.env.device_loop)
    e = cfg.env
    obs, _ = env.reset(seed=seed)
    wanted = torch.device(e.warp_device if e.backend == "warp" and e.warp_loop != "host" else "cpu")
    loop = make_device_loop(env, cfg, wanted, follower and follower.terminator)
    device = loop.device if loop is not None else torch.device("cpu")  # (auto on a task it does not run: the host)
    policy.to(device)
    disc.to(device)
    log.info("actor %s: %s", actor_id, describe_precision(cfg.train.precision, device))
    set_precision((policy, disc), cfg.train.precision, device)  # the rollout's forward at the learner's precision
    gen = torch.Generator(device=device).manual_seed(seeds.stream(seed, seeds.ACTION_NOISE))
    stop = stops.event
    # compact segments send each state once (cluster/wire.py); the frame is one Φ of the AMP window
    frame_dim = model_dims(cfg, env.character).amp_obs_dim // cfg.env.num_amp_obs_steps if c.wire_format == "compact" else None
    sub = store.subscribe("policy")
    version = None  # the policy version of the last rollout (the heartbeat reports it)
    started = time.time()
    sender = Sender(cfg, replay_address, actor_id)
    steps = 0
    t0 = time.perf_counter()
    tm = telemetry or Telemetry("actor", store.run_id)
    tm.add_collector(lambda: [("amprl_actor_messages_sent_total", sender.sent, {}),
                              ("amprl_actor_messages_resent_total", sender.resent, {}),
                              ("amprl_actor_reconnects_total", sender.reconnects, {})])
    for name in ("amprl_env_steps_total", "amprl_actor_lag_wait_seconds_total", "amprl_style_terminations_total"):
        tm.inc(name, 0)

    def beat():
        while not stop.wait(c.heartbeat_seconds):
            try:
                store.heartbeat(actor_id, c.heartbeat_ttl_seconds, pid=os.getpid(), host=socket.gethostname(),
                                num_envs=n, backend=backend, env_steps=steps, policy_version=list(version or (0, 0)),
                                steps_per_second=steps / max(time.perf_counter() - t0, 1e-9), acked=sender.acked,
                                reconnects=sender.reconnects, rejected=sender.rejected, metrics=tm.address)
            except REDIS_DOWN as e:  # (the main loop meets the same outage and decides; keep beating meanwhile)
                log.warning("actor %s: heartbeat not written: Redis unreachable (%s)", actor_id, e)

    backend = cfg.env.backend if cfg.env.backend == "mujoco" else f"warp:{cfg.env.warp_device}"
    store.heartbeat(actor_id, c.heartbeat_ttl_seconds, pid=os.getpid(), num_envs=n, backend=backend, env_steps=0,
                    metrics=tm.address)
    threading.Thread(target=beat, name="heartbeat", daemon=True).start()
    where = "" if e.backend == "mujoco" else (", device loop" if loop is not None else ", host loop")
    print(f"actor {actor_id}: {n} envs on {backend}{where}, seed {seed}, replay {replay_address}, run {store.run_id}",
          flush=True)
    version_wait = WaitLog(f"actor {actor_id}: policy weights in Redis")
    if loop is not None:
        obs = loop.observe()
    rollouts = 0
    budget = LagBudget(c.max_policy_lag, give_up_seconds=c.sample_timeout_seconds / 4)
    budget.start(time.monotonic())
    try:
        with store.outage_ends(stop):  # (inside the try: its finally sets stop)
            while not stop.is_set() and (max_rollouts is None or rollouts < max_rollouts):
                if sender.fatal is not None:
                    raise AmprlError(sender.fatal)
                if budget.queued:
                    lost = budget.on_taken(store.consumed_seq(actor_id), time.monotonic())
                    if lost is not None:
                        log.warning("actor %s: rollout up to seq_no %d not taken by the learner for %.0f s (lost with a "
                                    "replay restart?); no longer waiting for it", actor_id, lost, budget.give_up_seconds)
                # Read "busy" before the weights: the learner clears it only after publishing, so a False here
                # means the version fetched next is the newest one this batch will produce.
                busy_incarnation = store.learner_busy()
                head = store.latest("policy")  # the small pointer; the blob only when the version is new
                # (a mark left by a learner incarnation that died mid-update is not this learner's: ignored)
                busy = head is not None and busy_incarnation == head["incarnation"]
                if head is not None and (head["incarnation"], head["updates"]) != budget.version:
                    got = store.latest_weights("policy")
                    if got is not None:
                        head, state = got
                        policy.load_state_dict(state)
                        budget.on_version((head["incarnation"], head["updates"]))
                        if head["published_at"] >= started:  # (not versions published before this actor existed)
                            tm.observe("amprl_weight_apply_latency_seconds", time.time() - head["published_at"], kind="policy")
                        tm.set("amprl_policy_version_updates", head["updates"])
                        tm.set("amprl_policy_version_incarnation", head["incarnation"])
                decision = budget.decide(busy, None if head is None else (head["incarnation"], head["updates"]),
                                         time.monotonic())
                if decision is not Decision.COLLECT:
                    if budget.version is None:
                        version_wait.waiting("no policy published yet for this run")
                    t_wait = time.perf_counter()
                    if decision is Decision.WAIT_VERSION:
                        sub.get_message(timeout=0.5)  # wait for a new version (pub/sub), then poll again
                    else:
                        time.sleep(0.01)
                    tm.inc("amprl_actor_lag_wait_seconds_total", time.perf_counter() - t_wait)
                    continue
                version_wait.done()
                version = budget.version
                log.debug("actor %s: rollout with policy %s (%d queued, learner busy %s)", actor_id, version,
                          len(budget.queued), busy)
                t_rollout = time.monotonic()
                apply_time_limit(env, cfg, version[1])  # the curriculum's limit for this policy version
                if follower is not None:
                    follower.refresh()
                if loop is None:
                    rollout, obs = collect_rollout(env, policy, obs, cfg.train.steps_per_iteration, gen, version,
                                                   terminate=follower and follower.terminator)
                else:  # (on the device; one copy of the whole rollout to the host, for the wire)
                    rollout, obs = collect_device_rollout(loop, policy, obs, cfg.train.steps_per_iteration, gen, version)
                    rollout = rollout.to("cpu")
                if follower is not None:
                    tm.inc("amprl_style_terminations_total", follower.terminator.take_ended())
                rollouts += 1
                steps += rollout.num_samples
                tm.inc("amprl_env_steps_total", rollout.num_samples)
                segs = [segment_to_proto(s, frame_dim) for s in rollout_segments(rollout, actor_id)]
                for msg in pack(segs, c.message_bytes):
                    seq = sender.send(msg, transitions=len(msg) * cfg.train.steps_per_iteration)
                budget.on_collected(seq, time.monotonic(), time.monotonic() - t_rollout)
    except Stopping:
        max_rollouts = None  # (SIGTERM / SIGINT: the clean-up below is all that is left to do, in FLUSH_SECONDS)
    finally:
        stops.armed = False
        stop.set()
        # a run of max_rollouts that ended by itself waits longer for its last acks (tests count on them)
        flush = 0.0 if sender.fatal is not None else (FLUSH_SECONDS if max_rollouts is None else 5.0)
        messages, transitions = sender.flush(flush)
        sender.stop()
        try:
            sub.close()
        except REDIS_DOWN:
            pass
    dropped = f"; {messages} messages ({transitions:,} transitions) unacknowledged, dropped" if messages else ""
    print(f"actor {actor_id} stopped: {steps:,} env steps, {sender.acked} messages acked{dropped}", flush=True)
