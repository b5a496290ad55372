"""The learner service: PPO on batches from the replay, style reward from the latest D weights.

Each iteration, the embedded order: take a batch of >= ``steps_per_iteration × num_envs`` fresh
transitions (SamplePPO) → score it with the newest discriminator weights in Redis → GAE → PPO
(behaviour log-probs keep the ratio right for lagged data) → publish the policy's whole state dict
(normaliser included) as a new version ``(incarnation, updates)``. It owns the run folder
(config.yaml, checkpoint.pt, metrics.jsonl, history.jsonl, tb/), in the embedded trainer's format,
so ``amprl eval / render / plot / export`` work on it; on restart it resumes from its checkpoint
with an incarnation above every one this run has published. A restart of this run (same run id) that
finds the folder started but never checkpointed starts the run again in it (``restart=True``; the
rows of the lost start move to ``metrics.superseded.jsonl``); a folder of another run is refused.
Its "mid-update" mark in Redis is cleared at start-up and on every exit path it lives through.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import grpc
import numpy as np
import torch

from amprl.algo.agent import AMPAgent
from amprl.nn.precision import describe_precision
from amprl.algo.lag import policy_lag
from amprl.builder import build_motion_library, model_dims
from amprl.checkpoint import save_checkpoint
from amprl.config import Config
from amprl.errors import AmprlError
from amprl.run_folder import CHECKPOINT, MetricsLogger, read_history
from amprl.run_open import resume_run, start_run
from amprl.telemetry import DISC_ROW_KEYS, Telemetry
from amprl.v1 import amprl_pb2 as pb
from amprl.v1 import amprl_pb2_grpc as pb_grpc
from cluster.rpc import Server, StatusService, channel
from cluster.store import REDIS_DOWN, Store
from cluster.waiting import WaitLog, call
from cluster.wire import segment_from_proto, segments_to_rollout, version_proto

log = logging.getLogger("amprl")
DRIVER = "cluster"


class Learner:
    """Drives :class:`amprl.algo.agent.AMPAgent`'s policy side on batches from the replay."""

    def __init__(self, cfg: Config, run_dir: Path, store: Store, device: str = "cpu"):
        self.cfg, self.run_dir, self.store = cfg, Path(run_dir), store
        self.device = torch.device(device)
        torch.set_num_threads(cfg.cluster.learner_threads)
        self.lib = build_motion_library(cfg)
        self.dims = model_dims(cfg, self.lib.character)
        self.agent = AMPAgent(cfg, self.dims, self.lib, self.device, train_disc=False)
        self.policy, self.disc = self.agent.policy, self.agent.disc
        self.iteration = self.samples = self.incarnation = 0
        self.disc_version: tuple[int, int] | None = None
        self.disc_meta: dict = {}
        self.stale_dropped = 0
        self.scoring_fallback = False  # this batch was scored by a D other than the one it should have been
        self.scoring_fallbacks = 0  # (since this learner started)
        self.telemetry = Telemetry("learner", store.run_id)
        self.started = time.time()

    @property
    def updates(self) -> int:
        return self.agent.updates

    @property
    def version(self) -> tuple[int, int]:
        return (self.incarnation, self.updates)

    # ------------------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        a = self.agent
        return {"driver": DRIVER, "config": self.cfg.model_dump(mode="json"), **a.policy_state(),
                "disc": self.disc.state_dict(), "torch_ppo_rng": a.ppo_gen.get_state(),
                "counters": {"iteration": self.iteration, "samples": self.samples, "updates": a.updates,
                             "incarnation": self.incarnation, **a.strength_counters()}}

    def load_state_dict(self, s: dict) -> None:
        # (the driver and the saved config were checked by amprl.run_open.checkpoint_state)
        a = self.agent
        a.load_policy_state(s)
        self.disc.load_state_dict(s["disc"])
        a.ppo_gen.set_state(s["torch_ppo_rng"] if "torch_ppo_rng" in s else s["torch_rng"])  # (before 2026-12-21)
        c = s["counters"]
        self.iteration, self.samples, a.updates = int(c["iteration"]), int(c["samples"]), int(c["updates"])
        self.incarnation = int(c["incarnation"]) + 1
        a.load_strength_counters(c)
        a.restore_config_settings()

    def save(self) -> None:
        save_checkpoint(self.state_dict(), self.run_dir / CHECKPOINT)

    def publish(self) -> None:
        head = self.store.publish("policy", self.version, self.policy.state_dict(), meta={"samples": self.samples})
        self.telemetry.set("amprl_policy_version_updates", self.version[1])
        self.telemetry.set("amprl_policy_version_incarnation", self.version[0])
        self.telemetry.set("amprl_weight_publish_bytes", head["bytes"], kind="policy")

    # ------------------------------------------------------------------------------ one iteration
    def refresh_disc(self) -> None:
        """Score with the embedded trainer's D: the newest version that has not yet trained on this
        batch, i.e. at most ``iteration`` D rounds (one round per batch inserted before this one).
        A D that is behind is used as it is; one that is ahead is read at that earlier version."""
        head = self.store.latest("disc")
        if head is None:
            return
        self.disc_meta = head.get("meta", {})  # D health as of its newest round (the metrics row reports it)
        target = AMPAgent.scoring_disc_round(self.iteration, head["updates"])
        v = (head["incarnation"], target)
        if v == self.disc_version:
            return
        state = self.store.fetch_version("disc", *v) if target != head["updates"] else self.store.fetch(head)
        if state is None:  # expired, or from a D incarnation that never reached it: the newest then, which may
            got = self.store.latest_weights("disc")  # have trained on this batch (counted, and flagged in the row)
            if got is None:
                return
            head, state = got
            v = (head["incarnation"], head["updates"])
            self.scoring_fallback = True
            self.scoring_fallbacks += 1
        self.disc.load_state_dict({k: t.to(self.device) for k, t in state.items()})
        self.disc_version = v
        if v[1] == head["updates"] and head["published_at"] >= self.started:  # its publish time is in the head
            self.telemetry.observe("amprl_weight_apply_latency_seconds", max(0.0, time.time() - head["published_at"]),
                                   kind="disc")
        self.telemetry.set("amprl_disc_version_rounds", v[1])

    def iteration_from(self, segments: list[pb.Segment], stale_dropped: int, t_wait: float) -> dict:
        t0 = time.perf_counter()
        # validated once, by the replay: here only shapes and lengths are checked (the views need them)
        segs = [segment_from_proto(s, self.dims, self.cfg.train.steps_per_iteration, copy=False, check=False)
                for s in segments]
        rollout = segments_to_rollout(segs).to(self.device)
        lags = [policy_lag(s.policy_version, self.version) for s in segs]
        if None in lags:  # the replay drops these (lost policies): one here is a bug, not data to train on
            raise RuntimeError(f"the replay handed out a segment of a policy this learner never had: {segs[lags.index(None)].policy_version}")
        self.scoring_fallback = False
        self.refresh_disc()
        T = rollout.task_rewards.shape[0]  # the batch is flat [T·N], env (segment) index fastest
        # D's round is the discriminator service's: the row reports its newest one
        m = self.agent.iteration(rollout, lambda: {k: v for k, v in self.disc_meta.items() if k.startswith("disc_")},
                                 torch.tensor(lags).repeat(T))
        self.publish()
        t1 = time.perf_counter()
        self.iteration += 1
        self.samples += rollout.num_samples
        self.stale_dropped += stale_dropped
        m.update({"iteration": self.iteration, "samples": self.samples, "collect_seconds": t_wait,
                  "update_seconds": t1 - t0, "disc_scoring_fallback": self.scoring_fallback,
                  "disc_scoring_fallbacks": self.scoring_fallbacks,
                  "samples_per_second": rollout.num_samples / max(t1 - t0 + t_wait, 1e-9),
                  "policy_lag_mean": float(np.mean(lags)), "policy_lag_max": int(max(lags)),
                  "policy_lag_counts": np.bincount(lags).tolist(), "wall_time": time.time(),
                  "stale_dropped_segments": stale_dropped, "disc_version": list(self.disc_version or (0, 0))})
        tm = self.telemetry
        tm.observe_row(m, skip=DISC_ROW_KEYS)  # the D metrics in the row are the discriminator's; it exports them
        tm.inc("amprl_iterations_total")
        tm.inc("amprl_disc_scoring_fallbacks_total", int(self.scoring_fallback))
        tm.inc("amprl_trained_samples_total", rollout.num_samples)
        for lag in lags:
            tm.observe("amprl_policy_lag_updates", lag)
        return m


def started_by(run_dir: Path) -> str | None:
    """The run id that started the run in ``run_dir`` (its history's first start), or None."""
    starts = [h for h in read_history(run_dir) if h.get("event") == "start"]
    return starts[0].get("run_id") if starts else None


def open_learner(cfg: Config, run_dir: Path, store: Store, resume: bool, overwrite: bool, device: str,
                 restart: bool = False):
    """The learner of a new run folder (refused if one is there, unless ``overwrite``) or of the one to resume,
    as a context manager holding the folder's lock (:mod:`amprl.run_open`: the embedded trainer's guards and
    clean-up). ``restart``: a folder this run (``store.run_id``) started but never checkpointed is started again."""
    tag = {"driver": DRIVER, "run_id": store.run_id}
    if resume and (run_dir / CHECKPOINT).exists():
        def resumed(state: dict) -> Learner:
            learner = Learner(cfg, run_dir, store, device)
            learner.load_state_dict(state)
            learner.incarnation = next_incarnation(store, learner.incarnation)
            return learner

        return _first(resume_run(run_dir, cfg, resumed, driver=DRIVER, history=tag, device=device))

    def fresh() -> Learner:
        learner = Learner(cfg, run_dir, store, device)
        learner.incarnation = next_incarnation(store, 0)
        return learner

    again = restart and not overwrite and started_by(run_dir) == store.run_id
    if again:
        print(f"learner: {run_dir} was started by this run ({store.run_id}) but never checkpointed: starting it "
              "again", flush=True)
        tag["reason"] = "the previous learner of this run stopped before its first checkpoint"
    return start_run(cfg, run_dir, fresh, overwrite, restart=again, history=tag, device=device)


@contextmanager
def _first(opened):
    with opened as (learner, _changes):
        yield learner


def next_incarnation(store: Store, at_least: int) -> int:
    """Above every policy incarnation this run has published, so no version (incarnation, updates) is
    ever published twice with different weights (two restarts from one checkpoint)."""
    head = store.latest("policy")
    return max(at_least, head["incarnation"] + 1) if head is not None else at_least


def serve(cfg: Config, run_dir: Path, store: Store, replay_address: str, resume: bool = False, overwrite: bool = False,
          device: str = "cpu", port: int | None = None, metrics_port: int | None = None, host: str | None = None,
          restart: bool = False) -> str:
    """Train until ``train.max_samples`` or SIGINT/SIGTERM; checkpoint and return why it stopped."""
    run_dir = Path(run_dir)
    store.ride_out(cfg.cluster.redis_outage_seconds)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    with open_learner(cfg, run_dir, store, resume, overwrite, device, restart=restart) as learner:
        store.set_learner_busy(None)  # a mark a killed predecessor left: not ours (readers ignore it anyway)
        store.put_config(cfg, str(run_dir))
        learner.publish()
        try:
            return _train(learner, cfg, run_dir, store, replay_address, resume or restart, stop, port, metrics_port, host)
        finally:
            try:
                store.ride_out(0)  # one try, no retries: on the way out (readers ignore a stale mark anyway)
                store.set_learner_busy(None)
            except REDIS_DOWN:  # (Redis went first: the mark goes with it, or its TTL ends it)
                pass


def _train(learner: Learner, cfg: Config, run_dir: Path, store: Store, replay_address: str, resumed: bool,
           stop: threading.Event, port, metrics_port, host) -> str:
    t_start, s_start = time.perf_counter(), learner.samples
    rate = lambda: (learner.samples - s_start) / max(time.perf_counter() - t_start, 1e-9)  # noqa: E731
    metrics = learner.telemetry.serve(metrics_port, host or cfg.cluster.host) if metrics_port is not None else None
    server = Server(cfg.cluster, cfg.cluster.learner_port if port is None else port, host=host,
                    telemetry=learner.telemetry)
    pb_grpc.add_StatusServicer_to_server(
        StatusService("learner", lambda: (learner.version, learner.samples, rate(), run_dir)), server.grpc)
    server.start(["amprl.v1.Status"])
    store.register("learner", server.address, pid=os.getpid(), incarnation=learner.incarnation, run_dir=str(run_dir),
                   metrics=metrics)
    print(f"learner serving on {server.address} (run {store.run_id}, folder {run_dir}, policy version "
          f"{learner.version}, {describe_precision(cfg.train.precision, learner.device)})", flush=True)
    replay = pb_grpc.ReplayStub(channel(cfg.cluster, replay_address))
    logger = MetricsLogger(run_dir, resume_samples=learner.samples if resumed else None)
    batch = cfg.train.steps_per_iteration * cfg.env.num_envs
    wait = WaitLog(f"learner: a batch of {batch:,} transitions from the replay at {replay_address}")
    try:
        with store.outage_ends(stop):
            while learner.samples < cfg.train.max_samples and not stop.is_set():
                t0 = time.perf_counter()
                req = pb.SamplePPORequest(min_transitions=batch, learner_version=version_proto(learner.version),
                                          max_policy_lag=cfg.cluster.max_policy_lag)
                try:
                    resp = call(replay.SamplePPO, req, cfg.cluster.sample_timeout_seconds, stop)
                except grpc.RpcError as e:
                    if e.code() in (grpc.StatusCode.DEADLINE_EXCEEDED, grpc.StatusCode.UNAVAILABLE):
                        wait.waiting(f"{e.code().name}: {e.details()}")
                        continue  # no data yet / replay restarting: ask again
                    raise AmprlError(f"replay at {replay_address}: {e.code().name}: {e.details()}") from None
                if resp is None:  # asked to stop while waiting
                    break
                wait.done()
                store.set_learner_busy(learner.incarnation)
                try:
                    m = learner.iteration_from(list(resp.segments), resp.stale_dropped, time.perf_counter() - t0)
                finally:
                    store.set_learner_busy(None)
                logger.log(m)
                learner.telemetry.set("amprl_live_actors", len(store.live_actors()))
                store.set_status("learner", {"version": list(learner.version), "samples": learner.samples,
                                             "iteration": learner.iteration, "samples_per_second": rate(),
                                             "style_reward": m["style_reward"], "episode_length": m["episode_length"]})
                print(f"it {m['iteration']:5d}  samples {m['samples']:>10,}  style {m['style_reward']:.3f}  "
                      f"task {m['task_reward']:.3f}  ep.len {m['episode_length']:6.1f}  lag {m['policy_lag_mean']:.2f}",
                      flush=True)
                if learner.iteration % cfg.train.checkpoint_every == 0:
                    learner.save()
    finally:
        learner.save()
        logger.close()
        server.stop()
    reason = "max_samples" if learner.samples >= cfg.train.max_samples else "interrupted"
    print(f"learner {'stopped' if reason == 'interrupted' else 'done'}: {learner.samples:,} samples, "
          f"{learner.iteration} iterations; checkpoint {run_dir / CHECKPOINT}", flush=True)
    return reason
