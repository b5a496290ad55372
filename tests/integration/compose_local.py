"""Run docker-compose.yml's amprl services as local processes (there is no Docker engine here).

The file is resolved by a real compose implementation (Debian's ``docker-compose config``: anchors,
env files and defaults applied) when it is installed, else read as YAML. Each service that uses
the amprl image runs its ``command`` with its ``environment``, with compose's network mapped onto
loopback: service hostnames → 127.0.0.1, each service's container ports → free local ports, the
``runs`` volume → a folder. Health checks run as the same local commands.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import yaml

from tests.conftest import REPO

COMPOSE = REPO / "docker-compose.yml"
AMPRL_IMAGE = "amprl:latest"


def resolved() -> dict:
    if shutil.which("docker-compose"):
        out = subprocess.run(["docker-compose", "-f", str(COMPOSE), "config"], capture_output=True, text=True,
                             check=True, cwd=REPO).stdout
        return yaml.safe_load(out)
    raise RuntimeError("docker-compose (Debian's, 1.29) is not installed: .ci/run installs it")


def start_order(services: dict) -> list[str]:
    done: list[str] = []
    while len(done) < len(services):
        ready = [n for n, s in services.items() if n not in done and all(d in done for d in (s.get("depends_on") or {}))]
        if not ready:
            raise ValueError("docker-compose.yml: depends_on has a cycle")
        done += sorted(ready)
    return done


class LocalCompose:
    """``docker compose up`` for the amprl services, as local processes against a real Redis."""

    def __init__(self, tmp: Path, redis_url: str, run_id: str, extra_env: dict[str, dict[str, str]] | None = None):
        from tests.integration.cluster_procs import free_port

        self.spec = resolved()
        self.services = {n: s for n, s in self.spec["services"].items() if s.get("image") == AMPRL_IMAGE}
        self.tmp, self.redis_url, self.run_id = tmp, redis_url, run_id
        self.extra_env = extra_env or {}
        self.names = set(self.spec["services"])
        # every container port an amprl service listens on (AMPRL_PORT), and each one's metrics port
        self.ports = {n: {int(s["environment"][k]): free_port() for k in ("AMPRL_PORT",) if k in s["environment"]}
                      for n, s in self.services.items()}
        self.metrics = {n: free_port() for n in self.services}
        self.procs: dict[str, subprocess.Popen] = {}
        (tmp / "logs").mkdir(exist_ok=True)

    def _address(self, host: str, port: int) -> str:
        if host == "redis":
            return self.redis_url.split("//", 1)[1].split("/", 1)[0]
        return f"127.0.0.1:{self.ports[host][port]}"

    def map_value(self, service: str, key: str | None, value: str) -> str:
        value = str(value)
        if key == "AMPRL_REDIS_URL":
            return self.redis_url
        if key == "AMPRL_RUN_ID":
            return self.run_id
        if key == "AMPRL_HOST":
            return "127.0.0.1"
        if key == "AMPRL_METRICS_PORT":
            return str(self.metrics[service])
        if key == "AMPRL_PORT":
            return str(self.ports[service][int(value)])
        value = re.sub(r"\b([a-z][a-z0-9-]*):(\d+)\b",
                       lambda m: self._address(m.group(1), int(m.group(2))) if m.group(1) in self.names else m.group(0), value)
        value = re.sub(r"^127\.0\.0\.1:(\d+)$", lambda m: f"127.0.0.1:{self.ports[service].get(int(m.group(1)), m.group(1))}", value)
        return value.replace("/runs/", f"{self.tmp}/runs/")

    def env(self, name: str) -> dict[str, str]:
        s = self.services[name]
        env = {k: self.map_value(name, k, v) for k, v in (s.get("environment") or {}).items()}
        bin_dir = str(Path(sys.executable).parent)
        return {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", "PYTHONUNBUFFERED": "1", **env,
                **self.extra_env.get(name, {})}

    def command(self, name: str) -> list[str]:
        return [sys.executable, "-m", "amprl.cli.main", *[self.map_value(name, None, a) for a in self.services[name]["command"]]]

    def healthy(self, name: str) -> bool:
        hc = self.services[name].get("healthcheck")
        if not hc:
            return self.procs[name].poll() is None
        test = hc["test"]
        assert test[0] == "CMD" and test[1] == "amprl", f"{name}: health check must be an `amprl` command: {test}"
        cmd = [sys.executable, "-m", "amprl.cli.main", *[self.map_value(name, None, a) for a in test[2:]]]
        return subprocess.run(cmd, capture_output=True, env=self.env(name), timeout=30).returncode == 0

    def up(self, timeout: float = 180.0) -> None:
        for name in [n for n in start_order(self.spec["services"]) if n in self.services]:
            log = open(self.tmp / "logs" / f"{name}.log", "w")
            self.procs[name] = subprocess.Popen(self.command(name), cwd=self.tmp, env=self.env(name), stdout=log,
                                                stderr=subprocess.STDOUT)
            deadline = time.monotonic() + timeout
            while not self.healthy(name):
                if self.procs[name].poll() is not None or time.monotonic() > deadline:
                    raise AssertionError(f"{name} did not become healthy: {self.log(name)[-2000:]}")
                time.sleep(0.5)

    def log(self, name: str) -> str:
        return (self.tmp / "logs" / f"{name}.log").read_text()

    def down(self) -> None:
        import signal

        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs.values():
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
