"""Writes deploy/grafana/dashboards/amprl.json, the amprl Grafana dashboard (``python deploy/grafana/dashboard.py``).

The panels are data here (title, PromQL, unit); a test checks the JSON is what this script writes
and runs every panel's query against a real Prometheus that scraped a real local cluster.
``$run_id`` is a dashboard variable (label_values of amprl_iterations_total); ``$__rate_interval``
is Grafana's own rate window.
"""

from __future__ import annotations

import json
from pathlib import Path

OUT = Path(__file__).resolve().parent / "dashboards" / "amprl.json"
R = '{run_id=~"$run_id"}'
LEARN = '{run_id=~"$run_id", role=~"learner|trainer"}'
DISC = '{run_id=~"$run_id", role=~"discriminator|trainer"}'
RATE = "$__rate_interval"

# (row, [(title, unit, [(legend, expr)], extra)]); extra: a threshold or a band drawn as lines, y max
ROWS = [
    ("Rewards", [
        ("Style reward r_S", "none", [("{{run_id}} {{role}}", f"amprl_style_reward{LEARN}")], {}),
        ("Task reward r_G", "none", [("{{run_id}} {{role}}", f"amprl_task_reward{LEARN}")], {}),
        ("Combined reward", "none", [("{{run_id}} {{role}}", f"amprl_total_reward{LEARN}")], {}),
        ("Episode length", "none", [("{{run_id}} {{role}}", f"amprl_episode_length_steps{LEARN}"),
                                    ("time limit {{run_id}}", f"amprl_time_limit_steps{LEARN}")], {}),
    ]),
    ("Throughput", [
        ("Env steps / s", "ops", [("{{run_id}} {{role}}", f"sum by (run_id, role) (rate(amprl_env_steps_total{R}[{RATE}]))")], {}),
        ("Trained samples / s", "ops", [("{{run_id}}", f"sum by (run_id) (rate(amprl_trained_samples_total{LEARN}[{RATE}]))")], {}),
        ("Iteration update time", "s", [
            ("p50 {{run_id}}", f"histogram_quantile(0.5, sum by (le, run_id) (rate(amprl_update_seconds_bucket{LEARN}[{RATE}])))"),
            ("p99 {{run_id}}", f"histogram_quantile(0.99, sum by (le, run_id) (rate(amprl_update_seconds_bucket{LEARN}[{RATE}])))"),
        ], {}),
    ]),
    ("Staleness", [
        ("Mean policy lag of trained segments (updates)", "none", [
            ("{{run_id}}", f"sum by (run_id) (rate(amprl_policy_lag_updates_sum{R}[{RATE}])) / "
                           f"sum by (run_id) (rate(amprl_policy_lag_updates_count{R}[{RATE}]))")], {}),
        ("Segments dropped as stale / s", "ops", [
            ("{{run_id}}", f"sum by (run_id) (rate(amprl_replay_stale_dropped_segments_total{R}[{RATE}]))")], {}),
        ("Weight publish → applied", "s", [
            ("p50 {{kind}}", f"histogram_quantile(0.5, sum by (le, kind) (rate(amprl_weight_apply_latency_seconds_bucket{R}[{RATE}])))"),
            ("p99 {{kind}}", f"histogram_quantile(0.99, sum by (le, kind) (rate(amprl_weight_apply_latency_seconds_bucket{R}[{RATE}])))"),
        ], {}),
        ("Weight versions", "none", [
            ("policy {{role}}", f"max by (role) (amprl_policy_version_updates{R})"),
            ("D {{role}}", f"max by (role) (amprl_disc_version_rounds{R})"),
        ], {}),
    ]),
    ("Replay", [
        ("PPO queue", "none", [("queued", f"sum(amprl_replay_queue_transitions{R})"),
                               ("capacity", f"sum(amprl_replay_queue_capacity_transitions{R})")], {}),
        ("AMP table", "none", [("policy features", f"sum(amprl_replay_amp_table_transitions{R})")], {}),
        ("Transitions in / out per s", "ops", [
            ("inserted", f"sum(rate(amprl_replay_inserted_transitions_total{R}[{RATE}]))"),
            ("sampled", f"sum(rate(amprl_replay_sampled_transitions_total{R}[{RATE}]))")], {}),
        ("Time blocked (s per s)", "percentunit", [
            ("{{op}}", f"sum by (op) (rate(amprl_replay_blocked_seconds_total{R}[{RATE}]))")], {}),
        ("Rejected / duplicate messages per s", "ops", [
            ("invalid", f"sum(rate(amprl_replay_invalid_messages_total{R}[{RATE}]))"),
            ("duplicate", f"sum(rate(amprl_replay_duplicate_messages_total{R}[{RATE}]))")], {}),
    ]),
    ("Discriminator health", [
        ("D accuracy (warning at 0.99)", "percentunit", [
            ("reference {{run_id}}", f"amprl_disc_reference_accuracy_ratio{DISC}"),
            ("policy {{run_id}}", f"amprl_disc_policy_accuracy_ratio{DISC}"),
            ("unseen policy {{run_id}}", f"amprl_unseen_policy_accuracy_ratio{LEARN}")], {"threshold": 0.99, "max": 1.0}),
        ("D strength on the unseen batch (band 0.3-0.95)", "percentunit", [
            ("unseen policy {{run_id}}", f"amprl_unseen_policy_accuracy_ratio{LEARN}"),
            ("reference {{run_id}}", f"amprl_disc_reference_accuracy_ratio{DISC}"),
            ("state (+1 strong, -1 weak) {{run_id}}", f"amprl_disc_strength_state{LEARN}")],
         {"band": (0.3, 0.95), "max": 1.0}),
        ("Style reward spread over the batch", "none", [("{{run_id}}", f"amprl_style_reward_spread{LEARN}")], {}),
        ("Style reward saturated at 0 (share of the batch)", "percentunit",
         [("{{run_id}}", f"amprl_style_reward_zero_ratio{LEARN}")], {"max": 1.0}),
        ("D loss", "none", [("{{run_id}}", f"amprl_disc_loss{DISC}")], {}),
        ("D gradient penalty", "none", [("{{run_id}}", f"amprl_disc_grad_penalty{DISC}")], {}),
        ("D step size", "none", [("{{run_id}}", f"amprl_disc_learning_rate{DISC}")], {}),
    ]),
    ("PPO", [
        ("Policy loss", "none", [("{{run_id}}", f"amprl_ppo_policy_loss{LEARN}")], {}),
        ("Value loss", "none", [("{{run_id}}", f"amprl_ppo_value_loss{LEARN}")], {}),
        ("Approximate KL", "none", [("{{run_id}}", f"amprl_ppo_approx_kl{LEARN}")], {}),
        ("Clip fraction", "percentunit", [("{{run_id}}", f"amprl_ppo_clip_fraction_ratio{LEARN}")], {}),
    ]),
    ("Fleet and RPC", [
        ("Live actors", "none", [("heartbeats", f"max by (run_id) (amprl_live_actors{R})"),
                                 ("Insert streams", f"sum by (run_id) (amprl_replay_connected_streams{R})")], {}),
        ("Scrape targets up", "none", [("{{job}}", 'sum by (job) (up{job=~"amprl.*"})')], {}),
        ("RPC p99 by method", "s", [
            ("{{role}} {{method}}", f"histogram_quantile(0.99, sum by (le, role, method) "
                                    f"(rate(amprl_rpc_server_handled_seconds_bucket{R}[{RATE}])))")], {}),
        ("RPCs per s by method and code", "ops", [
            ("{{method}} {{code}}", f"sum by (method, code) (rate(amprl_rpc_server_handled_seconds_count{R}[{RATE}]))")], {}),
    ]),
]


def panel(pid: int, title: str, unit: str, targets: list, extra: dict, x: int, y: int) -> dict:
    defaults: dict = {"unit": unit, "custom": {"drawStyle": "line", "lineWidth": 1, "fillOpacity": 0}}
    if "threshold" in extra:
        defaults["thresholds"] = {"mode": "absolute", "steps": [{"color": "green", "value": None},
                                                               {"color": "red", "value": extra["threshold"]}]}
        defaults["custom"]["thresholdsStyle"] = {"mode": "line"}
    if "band" in extra:  # red outside [low, high]
        lo, hi = extra["band"]
        defaults["thresholds"] = {"mode": "absolute", "steps": [{"color": "red", "value": None},
                                                               {"color": "green", "value": lo},
                                                               {"color": "red", "value": hi}]}
        defaults["custom"]["thresholdsStyle"] = {"mode": "line"}
    if "max" in extra:
        defaults["max"] = extra["max"]
    return {"id": pid, "type": "timeseries", "title": title, "gridPos": {"h": 8, "w": 6, "x": x, "y": y},
            "datasource": {"type": "prometheus", "uid": "${datasource}"},
            "fieldConfig": {"defaults": defaults, "overrides": []},
            "options": {"legend": {"displayMode": "list", "placement": "bottom"}, "tooltip": {"mode": "multi"}},
            "targets": [{"refId": chr(ord("A") + i), "expr": expr, "legendFormat": legend,
                         "datasource": {"type": "prometheus", "uid": "${datasource}"}}
                        for i, (legend, expr) in enumerate(targets)]}


def dashboard() -> dict:
    panels, pid, y = [], 1, 0
    for row, items in ROWS:
        panels.append({"id": pid, "type": "row", "title": row, "collapsed": False, "gridPos": {"h": 1, "w": 24, "x": 0, "y": y},
                       "panels": []})
        pid, y = pid + 1, y + 1
        for k, (title, unit, targets, extra) in enumerate(items):
            panels.append(panel(pid, title, unit, targets, extra, x=6 * (k % 4), y=y + 8 * (k // 4)))
            pid += 1
        y += 8 * ((len(items) + 3) // 4)
    return {
        "uid": "amprl", "title": "amprl — AMP training", "tags": ["amprl"], "timezone": "browser",
        "schemaVersion": 39, "version": 1, "refresh": "10s", "time": {"from": "now-30m", "to": "now"},
        "editable": True, "graphTooltip": 1, "panels": panels,
        "templating": {"list": [
            {"name": "datasource", "type": "datasource", "query": "prometheus", "label": "Prometheus",
             "current": {}, "hide": 0},
            {"name": "run_id", "type": "query", "label": "run", "datasource": {"type": "prometheus", "uid": "${datasource}"},
             "query": {"query": "label_values(amprl_iterations_total, run_id)", "refId": "run_id"},
             "definition": "label_values(amprl_iterations_total, run_id)", "refresh": 2, "includeAll": True,
             "multi": True, "allValue": ".*", "current": {"text": "All", "value": "$__all"}, "hide": 0, "sort": 1},
        ]},
        "annotations": {"list": []},
    }


def render() -> str:
    return json.dumps(dashboard(), indent=1) + "\n"


if __name__ == "__main__":
    OUT.write_text(render())
    print(f"wrote {OUT}")
