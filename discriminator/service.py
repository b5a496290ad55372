"""The discriminator service: D rounds on replayed policy features vs reference features.

A round is the embedded trainer's D step: ``amp.updates_per_iteration × amp.batch_size`` policy
transitions from the replay's AMP table (SampleAMP — the replay's rate limiter holds D to the
embedded sample-to-insert ratio), as many reference transitions from the motion library, then
:func:`amprl.algo.amp.discriminator_round`. After each round the weights (normaliser included)
and the round's metrics are published to Redis as version ``(incarnation, rounds)``; every
``cluster.checkpoint_every_rounds`` rounds and at shutdown its state goes to
``discriminator.pt`` in the run folder, from which a restarted D resumes (``incarnation + 1``).
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from pathlib import Path

import grpc
import torch

from amprl.algo.agent import AMPAgent
from amprl.nn.precision import describe_precision
from amprl.builder import build_motion_library, model_dims
from amprl.checkpoint import load_checkpoint, save_checkpoint
from amprl.config import Config
from amprl.errors import AmprlError
from amprl.run_folder import DISC_CHECKPOINT as CHECKPOINT
from amprl.telemetry import Telemetry
from amprl.v1 import amprl_pb2 as pb
from amprl.v1 import amprl_pb2_grpc as pb_grpc
from cluster.rpc import Server, StatusService, channel
from cluster.store import Store
from cluster.waiting import WaitLog, call
from cluster.wire import WireError, tensor_from_proto

log = logging.getLogger("amprl")


class DiscriminatorLearner:
    """Drives :class:`amprl.algo.agent.AMPAgent`'s D side on policy features from the replay."""

    def __init__(self, cfg: Config, device: str = "cpu"):
        self.cfg = cfg
        self.device = torch.device(device)
        torch.set_num_threads(cfg.cluster.discriminator_threads)
        self.lib = build_motion_library(cfg)
        self.dims = model_dims(cfg, self.lib.character)
        self.agent = AMPAgent(cfg, self.dims, self.lib, self.device, train_policy=False)  # the embedded D's init
        self.disc = self.agent.disc
        self.incarnation = 0

    @property
    def rounds(self) -> int:
        return self.agent.rounds

    @property
    def version(self) -> tuple[int, int]:
        return (self.incarnation, self.rounds)

    def round(self, pol: torch.Tensor) -> dict:
        return self.agent.disc_step(pol)

    def state_dict(self) -> dict:
        return {**self.agent.disc_state(), "rng": self.agent.rng.bit_generator.state,
                "counters": {"rounds": self.rounds, "incarnation": self.incarnation}}

    def load_state_dict(self, s: dict) -> None:
        self.agent.load_disc_state(s)
        self.agent.rng.bit_generator.state = s["rng"]
        self.agent.rounds = int(s["counters"]["rounds"])
        self.incarnation = int(s["counters"]["incarnation"]) + 1
        self.agent.restore_config_settings()


def _next_batch(replay, n: int, dim: int, cfg: Config, stop: threading.Event, wait: WaitLog,
                address: str) -> tuple[torch.Tensor, int] | None:
    """The next ``n`` policy AMP observations from the replay (and how far ahead of the embedded ratio it is),
    waiting through a replay that is away; None when asked to stop. A malformed batch is an error."""
    while not stop.is_set():
        try:
            resp = call(replay.SampleAMP, pb.SampleAMPRequest(num_samples=n), cfg.cluster.sample_timeout_seconds, stop)
        except grpc.RpcError as e:
            if e.code() in (grpc.StatusCode.DEADLINE_EXCEEDED, grpc.StatusCode.UNAVAILABLE):
                wait.waiting(f"{e.code().name}: {e.details()}")
                continue
            raise AmprlError(f"replay at {address}: {e.code().name}: {e.details()}") from None
        if resp is None:
            return None
        wait.done()
        try:
            pol = torch.from_numpy(tensor_from_proto(resp.amp_obs, "amp_obs", "float32", (n, dim)).copy())
        except WireError as e:
            raise AmprlError(f"replay sent a malformed AMP batch: {e}") from None
        return pol, int(resp.ahead_transitions)
    return None


def serve(store: Store, replay_address: str, device: str = "cpu", port: int | None = None,
          cfg: Config | None = None, metrics_port: int | None = None, host: str | None = None) -> None:
    """Run D rounds until SIGTERM / SIGINT (the run's config comes from Redis, put there by the learner)."""
    saved, run_dir = store.get_config(timeout=120.0)
    cfg = cfg or saved
    store.ride_out(cfg.cluster.redis_outage_seconds)
    run_dir = Path(run_dir)
    d = DiscriminatorLearner(cfg, device)
    ckpt = run_dir / CHECKPOINT
    if ckpt.exists():
        d.load_state_dict(load_checkpoint(ckpt))
    n = d.agent.disc_samples_per_round
    if n == 0:
        raise AmprlError("amp.updates_per_iteration is 0: there is nothing for a discriminator service to do")
    t_start, r_start = time.perf_counter(), d.rounds
    rate = lambda: (d.rounds - r_start) * n / max(time.perf_counter() - t_start, 1e-9)  # noqa: E731
    tm = Telemetry("discriminator", store.run_id)
    tm.inc("amprl_disc_rounds_total", 0)
    metrics = tm.serve(metrics_port, host or cfg.cluster.host) if metrics_port is not None else None
    server = Server(cfg.cluster, cfg.cluster.discriminator_port if port is None else port, host=host, telemetry=tm)
    pb_grpc.add_StatusServicer_to_server(StatusService("discriminator", lambda: (d.version, d.rounds * n, rate(), run_dir)),
                                         server.grpc)
    server.start(["amprl.v1.Status"])
    store.register("discriminator", server.address, pid=os.getpid(), incarnation=d.incarnation, metrics=metrics)
    store.publish("disc", d.version, d.disc.state_dict(), meta={})
    tm.set("amprl_disc_version_rounds", d.rounds)
    print(f"discriminator serving on {server.address} (run {store.run_id}, version {d.version}, "
          f"{describe_precision(cfg.train.precision, d.agent.device)})", flush=True)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    replay = pb_grpc.ReplayStub(channel(cfg.cluster, replay_address))
    wait = WaitLog(f"discriminator: {n:,} policy transitions from the replay at {replay_address}")
    with store.outage_ends(stop):
        try:
            while not stop.is_set():
                got = _next_batch(replay, n, d.dims.amp_obs_dim, cfg, stop, wait, replay_address)
                if got is None:  # asked to stop while waiting
                    break
                pol, ahead = got
                m = d.round(pol)
                m["disc_sample_ahead_transitions"] = ahead  # 0 = the embedded D's data
                head = store.publish("disc", d.version, d.disc.state_dict(), meta=m)
                tm.observe_row(m)
                tm.inc("amprl_disc_rounds_total")
                tm.set("amprl_disc_version_rounds", d.rounds)
                tm.set("amprl_weight_publish_bytes", head["bytes"], kind="disc")
                store.set_status("discriminator", {"version": list(d.version), "rounds": d.rounds, **m})
                if d.rounds % cfg.cluster.checkpoint_every_rounds == 0:
                    save_checkpoint(d.state_dict(), ckpt)
        finally:
            save_checkpoint(d.state_dict(), ckpt)
            server.stop()
    print(f"discriminator stopped after {d.rounds} rounds; checkpoint {ckpt}", flush=True)
