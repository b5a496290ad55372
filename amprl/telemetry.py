"""Prometheus metrics of every amprl process: the embedded trainer (``amprl train --metrics-port``)
and each service role (``--metrics-port`` / ``AMPRL_METRICS_PORT``).

Every metric amprl exports is declared once, in :data:`METRICS` (kind, help text with its unit, extra
labels); the README's metrics reference is checked against this table by a test. Each process has
its own registry, served over HTTP by prometheus-client; every series carries ``run_id`` and
``role`` labels (trainer, learner, discriminator, replay, actor).
"""

from __future__ import annotations

import socket
from collections.abc import Iterable

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, start_http_server
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily

from amprl.errors import AmprlError

BASE_LABELS = ("run_id", "role")
LAG_BUCKETS = (0, 1, 2, 3, 5, 10, 20)
SECONDS_BUCKETS = (0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60)

# name: (kind, help, extra labels). Counters are named with their ``_total``.
METRICS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    # learning (trainer and learner: from the batch the policy last trained on)
    "amprl_style_reward": ("gauge", "Mean style reward r_S (discriminator) of the last trained batch", ()),
    "amprl_task_reward": ("gauge", "Mean task reward r_G of the last trained batch", ()),
    "amprl_total_reward": ("gauge", "Mean combined reward w_G*r_G + w_S*r_S of the last trained batch", ()),
    "amprl_episode_length_steps": ("gauge", "Mean length of the episodes that ended in the last batch, in control steps", ()),
    "amprl_fall_ratio": ("gauge", "Fraction of the episodes ended in the last batch that ended by early termination", ()),
    "amprl_time_limit_steps": ("gauge", "Episode time limit of the last trained batch, in control steps (the "
                               "env.episode_steps_start curriculum grows it)", ()),
    "amprl_iterations_total": ("counter", "PPO iterations completed", ()),
    "amprl_trained_samples_total": ("counter", "Transitions the policy has trained on", ()),
    "amprl_update_seconds": ("histogram", "Wall time of one iteration's scoring, GAE and PPO update, in seconds", ()),
    # PPO
    "amprl_ppo_policy_loss": ("gauge", "Clipped surrogate policy loss of the last PPO round", ()),
    "amprl_ppo_value_loss": ("gauge", "Value loss of the last PPO round", ()),
    "amprl_ppo_approx_kl": ("gauge", "Approximate KL(old || new) of the last PPO round", ()),
    "amprl_ppo_clip_fraction_ratio": ("gauge", "Fraction of samples whose ratio was clipped in the last PPO round", ()),
    # discriminator (trainer and discriminator)
    "amprl_disc_loss": ("gauge", "Discriminator loss of the last D round (LSGAN + penalties)", ()),
    "amprl_disc_reference_accuracy_ratio": ("gauge", "Fraction of reference samples D scores as reference (D > 0)", ()),
    "amprl_disc_policy_accuracy_ratio": ("gauge", "Fraction of policy samples D scores as policy (D < 0)", ()),
    "amprl_unseen_policy_accuracy_ratio": ("gauge", "Fraction of the newest batch's policy transitions, not yet "
                                           "trained on, that the scoring D classifies as policy (D < 0)", ()),
    "amprl_style_reward_spread": ("gauge", "Standard deviation of the style reward r_S over the last trained batch "
                                  "(near 0: D gives every transition the same reward, no gradient)", ()),
    "amprl_style_reward_zero_ratio": ("gauge", "Share of the last trained batch's transitions whose style reward is 0 "
                                      "(LSGAN's clip, D <= -1: saturated, no gradient)", ()),
    "amprl_disc_strength_state": ("gauge", "D strength on the unseen batch: 1 too strong (above "
                                  "amp.unseen_accuracy_band with the style reward 0 on most of the batch, for "
                                  "amp.strength_patience batches), -1 too weak (below the band), 0 neither", ()),
    "amprl_disc_learning_rate": ("gauge", "D's step size in its last round (amp.learning_rate; a resumed run's --set may change it)", ()),
    "amprl_disc_grad_penalty": ("gauge", "Mean squared gradient norm of D on reference samples (the penalty's term)", ()),
    "amprl_disc_rounds_total": ("counter", "Discriminator update rounds completed", ()),
    "amprl_disc_scoring_fallbacks_total": ("counter", "Batches the learner scored with the newest D because the D "
                                           "that had not trained on them had expired from Redis (that D may have "
                                           "seen the batch)", ()),
    # weight versions
    "amprl_policy_version_updates": ("gauge", "PPO updates of the policy version this process published (learner) "
                                     "or acts with (actor)", ()),
    "amprl_policy_version_incarnation": ("gauge", "Learner incarnation of that policy version", ()),
    "amprl_disc_version_rounds": ("gauge", "D rounds of the discriminator version published (discriminator) or "
                                  "scored with (learner)", ()),
    "amprl_weight_apply_latency_seconds": ("histogram", "Time from a weight version's publish to its use here, in seconds",
                                           ("kind",)),
    "amprl_weight_publish_bytes": ("gauge", "Size of the last published weight blob, in bytes", ("kind",)),
    # data path
    "amprl_env_steps_total": ("counter", "Control steps simulated (summed over envs)", ()),
    "amprl_policy_lag_updates": ("histogram", "Policy lag of each trained segment: learner updates since the "
                                 "segment's behaviour policy", ()),
    "amprl_live_actors": ("gauge", "Actors with a live heartbeat in Redis", ()),
    "amprl_actor_messages_sent_total": ("counter", "Insert messages sent (resends included)", ()),
    "amprl_actor_messages_resent_total": ("counter", "Insert messages sent again after a reconnect", ()),
    "amprl_actor_reconnects_total": ("counter", "Insert streams re-opened after an error", ()),
    "amprl_style_terminations_total": ("counter", "Episodes ended because the style reward stayed below "
                                       "amp.style_termination_reward (actors with it set)", ()),
    "amprl_actor_lag_wait_seconds_total": ("counter", "Time an actor waited so its data stays within max_policy_lag", ()),
    # replay (read from its tables at scrape time)
    "amprl_replay_inserted_segments_total": ("counter", "Segments stored in the PPO queue", ()),
    "amprl_replay_inserted_transitions_total": ("counter", "Transitions stored in the PPO queue", ()),
    "amprl_replay_sampled_segments_total": ("counter", "Segments handed to the learner (each once)", ()),
    "amprl_replay_sampled_transitions_total": ("counter", "Transitions handed to the learner", ()),
    "amprl_replay_stale_dropped_segments_total": ("counter", "Segments dropped for exceeding max_policy_lag", ()),
    "amprl_replay_stale_dropped_transitions_total": ("counter", "Transitions dropped for exceeding max_policy_lag", ()),
    "amprl_replay_invalid_messages_total": ("counter", "Insert messages rejected as malformed (INVALID_ARGUMENT)", ()),
    "amprl_replay_duplicate_messages_total": ("counter", "Resent Insert messages dropped as already stored", ()),
    "amprl_replay_double_consumed_total": ("counter", "Segments handed out twice (must stay 0)", ()),
    "amprl_replay_amp_samples_total": ("counter", "Policy AMP features sampled by the discriminator", ()),
    "amprl_replay_amp_rounds_ahead_total": ("counter", "D rounds that sampled while the AMP table held more than the "
                                            "round's share of inserts (the round may train on the batch it scores)", ()),
    "amprl_replay_amp_ahead_transitions_total": ("counter", "Policy transitions beyond the round's share, summed over "
                                                 "those rounds", ()),
    "amprl_replay_lost_transitions_total": ("counter", "Acked transitions a previous replay held when it died", ()),
    "amprl_replay_blocked_seconds_total": ("counter", "Time callers waited on a table, in seconds", ("op",)),
    "amprl_replay_queue_transitions": ("gauge", "Transitions waiting in the PPO queue", ()),
    "amprl_replay_queue_capacity_transitions": ("gauge", "Capacity of the PPO queue, in transitions", ()),
    "amprl_replay_amp_table_transitions": ("gauge", "Policy AMP features held for the discriminator", ()),
    "amprl_replay_connected_streams": ("gauge", "Open Insert streams (connected actors)", ()),
    # RPC (every gRPC server)
    "amprl_rpc_server_handled_seconds": ("histogram", "Server-side duration of an RPC (a whole stream for "
                                         "streaming methods), in seconds", ("method", "code")),
}

# metrics-row key → gauge, set by :meth:`Telemetry.observe_row`
ROW_GAUGES = {
    "style_reward": "amprl_style_reward", "task_reward": "amprl_task_reward", "total_reward": "amprl_total_reward",
    "episode_length": "amprl_episode_length_steps", "fall_rate": "amprl_fall_ratio",
    "policy_loss": "amprl_ppo_policy_loss", "value_loss": "amprl_ppo_value_loss", "approx_kl": "amprl_ppo_approx_kl",
    "clip_fraction": "amprl_ppo_clip_fraction_ratio", "disc_loss": "amprl_disc_loss",
    "disc_ref_accuracy": "amprl_disc_reference_accuracy_ratio",
    "disc_policy_accuracy": "amprl_disc_policy_accuracy_ratio", "disc_grad_penalty": "amprl_disc_grad_penalty",
    "unseen_policy_accuracy": "amprl_unseen_policy_accuracy_ratio",
    "style_reward_std": "amprl_style_reward_spread", "style_reward_zero_fraction": "amprl_style_reward_zero_ratio",
    "unseen_strength_state": "amprl_disc_strength_state",
    "time_limit": "amprl_time_limit_steps", "disc_learning_rate": "amprl_disc_learning_rate",
}
DISC_ROW_KEYS = frozenset(k for k in ROW_GAUGES if k.startswith("disc_"))


class Telemetry:
    """One process's metrics. ``Telemetry(role, run_id)``, then ``inc`` / ``set`` / ``observe`` by
    name (declared in :data:`METRICS`), and :meth:`serve` to expose them."""

    def __init__(self, role: str, run_id: str):
        self.role, self.run_id = role, run_id
        self.registry = CollectorRegistry()
        self._metrics: dict[str, object] = {}
        self.address: str | None = None

    def _metric(self, name: str):
        m = self._metrics.get(name)
        if m is None:
            if name not in METRICS:
                raise KeyError(f"{name} is not declared in amprl.telemetry.METRICS")
            kind, help_text, extra = METRICS[name]
            labels = (*BASE_LABELS, *extra)
            if kind == "counter":
                m = Counter(name.removesuffix("_total"), help_text, labels, registry=self.registry)
            elif kind == "gauge":
                m = Gauge(name, help_text, labels, registry=self.registry)
            else:
                buckets = LAG_BUCKETS if name.endswith("_updates") else SECONDS_BUCKETS
                m = Histogram(name, help_text, labels, buckets=buckets, registry=self.registry)
            self._metrics[name] = m
        return m

    def _child(self, name: str, labels: dict):
        return self._metric(name).labels(run_id=self.run_id, role=self.role, **labels)

    def inc(self, name: str, amount: float = 1.0, **labels) -> None:
        if amount:
            self._child(name, labels).inc(amount)
        else:
            self._child(name, labels)  # the series exists (at 0) from the start

    def set(self, name: str, value: float, **labels) -> None:
        self._child(name, labels).set(value)

    def observe(self, name: str, value: float, **labels) -> None:
        self._child(name, labels).observe(value)

    def observe_row(self, row: dict, skip: Iterable[str] = ()) -> None:
        """Set the learning gauges from an iteration's metrics row (keys in :data:`ROW_GAUGES`)."""
        skip = set(skip)
        for key, name in ROW_GAUGES.items():
            v = row.get(key)
            if key not in skip and isinstance(v, (int, float)) and v == v:  # NaN (no episode ended) is not set
                self.set(name, float(v))
        if "update_seconds" in row:
            self.observe("amprl_update_seconds", float(row["update_seconds"]))

    def add_collector(self, collect) -> None:
        """Series read at scrape time: ``collect()`` yields ``(name, value, extra_labels)``."""
        telemetry = self

        class _Collector:
            def collect(self):
                families = {}
                for name, value, extra in collect():
                    kind, help_text, extra_names = METRICS[name]
                    fam = families.get(name)
                    if fam is None:
                        cls = CounterMetricFamily if kind == "counter" else GaugeMetricFamily
                        fam = families[name] = cls(name.removesuffix("_total") if kind == "counter" else name, help_text,
                                                   labels=[*BASE_LABELS, *extra_names])
                    fam.add_metric([telemetry.run_id, telemetry.role, *[extra[k] for k in extra_names]], value)
                return list(families.values())

            def describe(self):
                return []

        self.registry.register(_Collector())

    def serve(self, port: int, host: str = "0.0.0.0") -> str:
        """Expose ``/metrics`` on ``host:port`` (0: a free port); returns ``host:port`` as bound."""
        try:
            server, _ = start_http_server(port, addr=host, registry=self.registry)
        except OSError as e:
            raise AmprlError(f"--metrics-port {port}: cannot listen on {host}:{port} ({e.strerror})") from None
        self.address = f"{socket.gethostname() if host in ('0.0.0.0', '::', '') else host}:{server.server_port}"
        return self.address
