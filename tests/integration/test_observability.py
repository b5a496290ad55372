"""Metrics, Prometheus and the Grafana dashboard against real processes: a real local cluster, a real
Prometheus (Debian's `prometheus`) scraping it with the shipped config, and `promtool`."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import pytest

from amprl.telemetry import METRICS
from tests.conftest import REPO
from tests.integration.cluster_procs import TINY, free_port, interrupt

SETS = [a for s in TINY for a in ("--set", s)]
ANY_PORT = ["--set", "cluster.replay_port=0", "--set", "cluster.learner_port=0", "--set", "cluster.discriminator_port=0"]
PROM = REPO / "deploy" / "prometheus"


def need(tool: str) -> str:
    """The tool's path; a missing tool fails the test (an install step, not an option)."""
    exe = shutil.which(tool)
    assert exe, f"{tool} is not on PATH: apt-get install prometheus (.ci/run does this)"
    return exe


def get(url: str, timeout: float = 5.0) -> str:
    with urllib.request.urlopen(url, timeout=timeout) as r:
        return r.read().decode()


def promtool(*args, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([need("promtool"), *args], input=stdin, capture_output=True, text=True, timeout=60)


def exported_names(text: str) -> set[str]:
    """Metric family names in an exposition, counters with their ``_total``."""
    names = set()
    for line in text.splitlines():
        m = re.match(r"# TYPE (\S+) (\S+)", line)
        if m:
            name, kind = m.groups()
            names.add(name if kind != "counter" or name.endswith("_total") else name + "_total")
    return names


def query(prom: str, expr: str) -> list:
    r = json.loads(get(f"{prom}/api/v1/query?" + urllib.parse.urlencode({"query": expr})))
    assert r["status"] == "success", (expr, r)
    return r["data"]["result"]


def panel_exprs(run_id: str) -> list[tuple[str, str]]:
    """Every panel query of the shipped dashboard, with Grafana's variables filled in as Grafana would."""
    dash = json.loads((REPO / "deploy" / "grafana" / "dashboards" / "amprl.json").read_text())
    out = []
    for p in dash["panels"]:
        for t in p.get("targets", []):
            out.append((p["title"], t["expr"].replace("$run_id", run_id).replace("$__rate_interval", "20s")))
    return out


@pytest.fixture
def prometheus(tmp_path):
    """A real Prometheus running the shipped local.yml (+ rules) from a copy whose targets/ we fill."""
    conf = tmp_path / "prom"
    shutil.copytree(PROM, conf, ignore=shutil.ignore_patterns("targets"))
    (conf / "targets").mkdir()
    port = free_port()
    p = subprocess.Popen([need("prometheus"), f"--config.file={conf / 'local.yml'}", f"--storage.tsdb.path={tmp_path / 'tsdb'}",
                          f"--web.listen-address=127.0.0.1:{port}"], stdout=subprocess.DEVNULL,
                         stderr=open(tmp_path / "prometheus.log", "w"))
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while True:
        try:
            get(f"{url}/-/ready")
            break
        except OSError:
            assert p.poll() is None and time.monotonic() < deadline, (tmp_path / "prometheus.log").read_text()
            time.sleep(0.2)
    yield url, conf / "targets"
    p.terminate()
    p.wait(timeout=30)


def test_a_scraped_local_cluster_passes_promtool_and_feeds_every_dashboard_panel(tmp_path, prometheus):
    prom, targets_dir = prometheus
    run = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "amprl.cli.main", "cluster", "up", "--actors", "1", "--max-samples",
                          "100000000", "--out", str(run), *SETS, *ANY_PORT], cwd=REPO, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        targets_file = run / "prometheus_targets.json"
        deadline = time.monotonic() + 180
        while not (targets_file.exists() and len(json.loads(targets_file.read_text())[0]["targets"]) >= 4):
            assert p.poll() is None and time.monotonic() < deadline, p.communicate()
            time.sleep(0.5)
        (targets_dir / "run.json").symlink_to(targets_file)  # as the README says to
        run_id = json.loads((run / "cluster.json").read_text())["run_id"]
        # every endpoint's exposition passes `promtool check metrics` (names, units, types, help)
        seen: set[str] = set()
        targets = json.loads(targets_file.read_text())[0]["targets"]
        deadline = time.monotonic() + 120
        while True:  # until each role has trained / collected / served at least a little
            texts = {t: get(f"http://{t}/metrics") for t in targets}
            seen = set().union(*(exported_names(x) for x in texts.values()))
            if set(METRICS) <= seen or time.monotonic() > deadline:
                break
            time.sleep(1.0)
        for t, text in texts.items():
            r = promtool("check", "metrics", stdin=text)
            assert r.returncode == 0 and not r.stdout.strip() and not r.stderr.strip(), (t, r.stdout, r.stderr)
            assert f'run_id="{run_id}"' in text
        assert set(METRICS) <= seen, f"declared but exported by no role: {sorted(set(METRICS) - seen)}"
        # Prometheus (shipped config) scrapes all of them; then every panel's query returns data
        deadline = time.monotonic() + 90
        while True:
            up = query(prom, 'up{job="amprl"}')
            if len(up) >= 4 and all(u["value"][1] == "1" for u in up):
                break
            assert time.monotonic() < deadline, up
            time.sleep(1.0)
        time.sleep(12)  # a few scrapes (every 2 s) for the rate() windows
        empty = []
        for title, expr in panel_exprs(run_id):
            if not query(prom, expr):
                empty.append((title, expr))
        assert not empty, f"panels whose query returns no data from a real run: {empty}"
        roles = {u["metric"]["instance"]: u for u in up}
        assert len(roles) == len(targets)
        if os.environ.get("AMPRL_PANELS_PNG"):  # README picture: the reward panels' series from this run
            from tests.integration.panel_picture import save_reward_panels

            save_reward_panels(prom, run_id, Path(os.environ["AMPRL_PANELS_PNG"]))
    finally:
        out, err = interrupt(p)
    assert p.returncode == 0, err


def test_the_embedded_trainer_exports_the_same_learning_metrics_on_metrics_port(tmp_path):
    run = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "amprl.cli.main", "train", "--out", str(run), "--max-samples", "200000",
                          "--metrics-port", "0", *SETS], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        line = p.stdout.readline()
        while not line.startswith("metrics: "):
            assert line, p.communicate()
            line = p.stdout.readline()
        url = line.split()[1]
        deadline = time.monotonic() + 120
        while True:
            text = get(url)
            m = re.search(r'^amprl_iterations_total\{[^}]*\} (\S+)$', text, re.M)
            if m and float(m.group(1)) >= 2:
                break
            assert time.monotonic() < deadline, text
            time.sleep(0.2)
    finally:
        interrupt(p, timeout=120)
    r = promtool("check", "metrics", stdin=text)
    assert r.returncode == 0 and not r.stdout.strip(), r.stdout
    names = exported_names(text)
    for name in ("amprl_style_reward", "amprl_task_reward", "amprl_total_reward", "amprl_episode_length_steps",
                 "amprl_disc_reference_accuracy_ratio", "amprl_ppo_approx_kl", "amprl_env_steps_total",
                 "amprl_policy_version_updates", "amprl_disc_rounds_total"):
        assert name in names, name
    # the gauge is the style reward of the iteration the counter says (or the one being exported)
    k = int(float(m.group(1)))
    style = float(re.search(r'^amprl_style_reward\{[^}]*role="trainer"[^}]*\} (\S+)$', text, re.M).group(1))
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert style in (rows[k - 1]["style_reward"], rows[k]["style_reward"] if len(rows) > k else None)


def test_alert_rules_fire_on_a_saturating_or_stale_discriminator_and_a_stalled_learner_and_configs_check():
    r = promtool("test", "rules", str(REPO / "tests" / "prometheus" / "amprl.rules.test.yml"))
    assert r.returncode == 0 and "SUCCESS" in r.stdout, r.stdout + r.stderr
    for conf in ("prometheus.yml", "local.yml"):
        r = promtool("check", "config", str(PROM / conf))
        assert r.returncode == 0, r.stdout + r.stderr
        assert "4 rules found" in r.stdout


def test_the_shipped_dashboard_is_what_its_generator_writes_and_has_every_row():
    sys.path.insert(0, str(REPO / "deploy" / "grafana"))
    try:
        import dashboard
    finally:
        sys.path.pop(0)
    assert (REPO / "deploy" / "grafana" / "dashboards" / "amprl.json").read_text() == dashboard.render(), \
        "deploy/grafana/dashboards/amprl.json is stale: run python deploy/grafana/dashboard.py"
    d = dashboard.dashboard()
    rows = [p["title"] for p in d["panels"] if p["type"] == "row"]
    assert rows == ["Rewards", "Throughput", "Staleness", "Replay", "Discriminator health", "PPO", "Fleet and RPC"]
    ids = [p["id"] for p in d["panels"]]
    assert len(ids) == len(set(ids))
    acc = next(p for p in d["panels"] if p["title"].startswith("D accuracy"))
    assert acc["fieldConfig"]["defaults"]["thresholds"]["steps"][1]["value"] == 0.99
    assert acc["fieldConfig"]["defaults"]["custom"]["thresholdsStyle"]["mode"] == "line"
    used = {n for p in d["panels"] for t in p.get("targets", []) for n in re.findall(r"amprl_[a-z_]+", t["expr"])}
    base = {re.sub(r"_(bucket|sum|count)$", "", n) for n in used}
    assert base <= set(METRICS), f"dashboard queries undeclared metrics: {sorted(base - set(METRICS))}"
    prov = (REPO / "deploy" / "grafana" / "provisioning")
    assert "url: http://prometheus:9090" in (prov / "datasources" / "prometheus.yml").read_text()
    assert "path: /var/lib/grafana/dashboards" in (prov / "dashboards" / "amprl.yml").read_text()


def test_the_metrics_reference_page_lists_every_metric_with_its_type_and_meaning():
    ref = (REPO / "docs" / "metrics.md").read_text()  # (generated: python -m amprl.reference)
    rows = {m.group(1): (m.group(2), m.group(3).replace("\\|", "|"))
            for m in re.finditer(r"^\| `(amprl_\w+)` \| (\w+) \| [^|]* \| (.+) \|$", ref, re.M)}
    assert set(rows) == set(METRICS), (sorted(set(METRICS) - set(rows)), sorted(set(rows) - set(METRICS)))
    for name, (kind, meaning) in rows.items():
        assert (kind, meaning) == METRICS[name][:2], name
