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

import logging
import os
import signal
import socket
import threading
import time
import uuid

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
from amprl.errors import AmprlError
from cluster.store import REDIS_DOWN, Store
from cluster.waiting import WaitLog
from cluster.wire import rollout_segments, segment_to_proto
from actor.sender import Sender, pack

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
    actor = Actor(store, replay_address, num_envs, seed, cfg or store.get_config(timeout=120.0)[0], telemetry,
                  stops.event)
    actor.run(max_rollouts, stops)


class Actor:
    """One actor process's state: its env (and device loop), policy, lag budget, sender and telemetry."""

    def __init__(self, store: Store, replay_address: str, num_envs: int | None, seed: int | None, cfg: Config,
                 telemetry: Telemetry | None, stop: threading.Event):
        c = cfg.cluster
        store.ride_out(c.redis_outage_seconds)
        self.store, self.cfg, self.stop, self.replay_address = store, cfg, stop, replay_address
        self.id = new_actor_id()
        self.n = num_envs or c.actor_num_envs or max(1, cfg.env.num_envs // c.actors)
        self.seed = identity_seed(self.id, cfg.train.seed) if seed is None else seed
        torch.set_num_threads(1)
        torch.manual_seed(cfg.train.seed)
        self.env = build_env(cfg, seed=self.seed, num_envs=self.n)
        self.policy, _, disc = build_models(cfg, model_dims(cfg, self.env.character), self.env.motion_lib)
        self.follower = DiscFollower(store, disc, cfg, self.n) if cfg.amp.style_termination_reward is not None else None
        # a Warp actor on a GPU runs its policy there and the env's whole step too (env.warp_loop, amprl.env.device_loop)
        e = cfg.env
        self.obs, _ = self.env.reset(seed=self.seed)
        wanted = torch.device(e.warp_device if e.backend == "warp" and e.warp_loop != "host" else "cpu")
        self.loop = make_device_loop(self.env, cfg, wanted, self.follower and self.follower.terminator)
        device = self.loop.device if self.loop is not None else torch.device("cpu")  # (auto on a task it does not run)
        self.policy.to(device)
        disc.to(device)
        log.info("actor %s: %s", self.id, describe_precision(cfg.train.precision, device))
        set_precision((self.policy, disc), cfg.train.precision, device)  # the rollout's forward at the learner's precision
        self.gen = torch.Generator(device=device).manual_seed(seeds.stream(self.seed, seeds.ACTION_NOISE))
        # compact segments send each state once (cluster/wire.py); the frame is one Φ of the AMP window
        dims = model_dims(cfg, self.env.character)
        self.frame_dim = dims.amp_obs_dim // e.num_amp_obs_steps if c.wire_format == "compact" else None
        self.sub = store.subscribe("policy")
        self.version = None  # the policy version of the last rollout (the heartbeat reports it)
        self.started = time.time()
        self.sender = Sender(cfg, replay_address, self.id)
        self.steps = 0
        self.t0 = time.perf_counter()
        self.tm = tm = telemetry or Telemetry("actor", store.run_id)
        tm.add_collector(lambda: [("amprl_actor_messages_sent_total", self.sender.sent, {}),
                                  ("amprl_actor_messages_resent_total", self.sender.resent, {}),
                                  ("amprl_actor_reconnects_total", self.sender.reconnects, {})])
        for name in ("amprl_env_steps_total", "amprl_actor_lag_wait_seconds_total", "amprl_style_terminations_total"):
            tm.inc(name, 0)
        self.backend = e.backend if e.backend == "mujoco" else f"warp:{e.warp_device}"
        self.budget = LagBudget(c.max_policy_lag, give_up_seconds=c.sample_timeout_seconds / 4)
        self.version_wait = WaitLog(f"actor {self.id}: policy weights in Redis")

    def _beat(self) -> None:
        c = self.cfg.cluster
        while not self.stop.wait(c.heartbeat_seconds):
            try:
                self.store.heartbeat(
                    self.id, c.heartbeat_ttl_seconds, pid=os.getpid(), host=socket.gethostname(), num_envs=self.n,
                    backend=self.backend, env_steps=self.steps, policy_version=list(self.version or (0, 0)),
                    steps_per_second=self.steps / max(time.perf_counter() - self.t0, 1e-9), acked=self.sender.acked,
                    reconnects=self.sender.reconnects, rejected=self.sender.rejected, metrics=self.tm.address)
            except REDIS_DOWN as e:  # (the main loop meets the same outage and decides; keep beating meanwhile)
                log.warning("actor %s: heartbeat not written: Redis unreachable (%s)", self.id, e)

    def _start(self) -> None:
        self.store.heartbeat(self.id, self.cfg.cluster.heartbeat_ttl_seconds, pid=os.getpid(), num_envs=self.n,
                             backend=self.backend, env_steps=0, metrics=self.tm.address)
        threading.Thread(target=self._beat, name="heartbeat", daemon=True).start()
        where = "" if self.cfg.env.backend == "mujoco" else (", device loop" if self.loop is not None else ", host loop")
        print(f"actor {self.id}: {self.n} envs on {self.backend}{where}, seed {self.seed}, replay "
              f"{self.replay_address}, run {self.store.run_id}", flush=True)
        if self.loop is not None:
            self.obs = self.loop.observe()
        self.budget.start(time.monotonic())

    def _follow_policy(self) -> tuple[bool, dict | None]:
        """Load the newest policy when it is new; (the learner is busy producing a newer one, its head)."""
        budget, store = self.budget, self.store
        if budget.queued:
            lost = budget.on_taken(store.consumed_seq(self.id), time.monotonic())
            if lost is not None:
                log.warning("actor %s: rollout up to seq_no %d not taken by the learner for %.0f s (lost with a "
                            "replay restart?); no longer waiting for it", self.id, lost, budget.give_up_seconds)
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
                self.policy.load_state_dict(state)
                budget.on_version((head["incarnation"], head["updates"]))
                if head["published_at"] >= self.started:  # (not versions published before this actor existed)
                    self.tm.observe("amprl_weight_apply_latency_seconds", time.time() - head["published_at"],
                                    kind="policy")
                self.tm.set("amprl_policy_version_updates", head["updates"])
                self.tm.set("amprl_policy_version_incarnation", head["incarnation"])
        return busy, head

    def _wait(self, decision: Decision) -> None:
        if self.budget.version is None:
            self.version_wait.waiting("no policy published yet for this run")
        t_wait = time.perf_counter()
        if decision is Decision.WAIT_VERSION:
            self.sub.get_message(timeout=0.5)  # wait for a new version (pub/sub), then poll again
        else:
            time.sleep(0.01)
        self.tm.inc("amprl_actor_lag_wait_seconds_total", time.perf_counter() - t_wait)

    def _collect_and_send(self) -> None:
        cfg, budget = self.cfg, self.budget
        self.version_wait.done()
        self.version = version = budget.version
        t_rollout = time.monotonic()
        apply_time_limit(self.env, cfg, version[1])  # the curriculum's limit for this policy version
        if self.follower is not None:
            self.follower.refresh()
        if self.loop is None:
            rollout, self.obs = collect_rollout(self.env, self.policy, self.obs, cfg.train.steps_per_iteration,
                                                self.gen, version, terminate=self.follower and self.follower.terminator)
        else:  # (on the device; one copy of the whole rollout to the host, for the wire)
            rollout, self.obs = collect_device_rollout(self.loop, self.policy, self.obs, cfg.train.steps_per_iteration,
                                                       self.gen, version)
            rollout = rollout.to("cpu")
        if self.follower is not None:
            self.tm.inc("amprl_style_terminations_total", self.follower.terminator.take_ended())
        self.steps += rollout.num_samples
        self.tm.inc("amprl_env_steps_total", rollout.num_samples)
        segs = [segment_to_proto(s, self.frame_dim) for s in rollout_segments(rollout, self.id)]
        for msg in pack(segs, cfg.cluster.message_bytes):
            seq = self.sender.send(msg, transitions=len(msg) * cfg.train.steps_per_iteration)
        budget.on_collected(seq, time.monotonic(), time.monotonic() - t_rollout)

    def run(self, max_rollouts: int | None, stops: StopSignals) -> None:
        """Collect and send until stopped (or ``max_rollouts``), then flush what is unacknowledged and say so."""
        self._start()
        rollouts = 0
        try:
            with self.store.outage_ends(self.stop):  # (inside the try: its finally sets stop)
                while not self.stop.is_set() and (max_rollouts is None or rollouts < max_rollouts):
                    if self.sender.fatal is not None:
                        raise AmprlError(self.sender.fatal)
                    busy, head = self._follow_policy()
                    decision = self.budget.decide(busy, None if head is None else (head["incarnation"], head["updates"]),
                                                  time.monotonic())
                    if decision is not Decision.COLLECT:
                        self._wait(decision)
                        continue
                    log.debug("actor %s: rollout with policy %s (%d queued, learner busy %s)", self.id,
                              self.budget.version, len(self.budget.queued), busy)
                    self._collect_and_send()
                    rollouts += 1
        except Stopping:
            max_rollouts = None  # (SIGTERM / SIGINT: the clean-up below is all that is left to do, in FLUSH_SECONDS)
        finally:
            stops.armed = False
            self.stop.set()
            # a run of max_rollouts that ended by itself waits longer for its last acks (tests count on them)
            flush = 0.0 if self.sender.fatal is not None else (FLUSH_SECONDS if max_rollouts is None else 5.0)
            messages, transitions = self.sender.flush(flush)
            self.sender.stop()
            try:
                self.sub.close()
            except REDIS_DOWN:
                pass
        dropped = f"; {messages} messages ({transitions:,} transitions) unacknowledged, dropped" if messages else ""
        print(f"actor {self.id} stopped: {self.steps:,} env steps, {self.sender.acked} messages acked{dropped}",
              flush=True)
