"""``amprl cluster up`` (every role as a local process) and ``amprl cluster status``.

Start order: Redis (a ``redis-server`` child on a free port when no URL is given) → learner (it
creates the run folder and puts the run's config and the first policy into Redis) → replay →
discriminator → actors. The learner stops by itself at ``train.max_samples``; Ctrl-C (or SIGTERM)
asks it to finish its iteration and checkpoint. Then the others are stopped (SIGTERM: the
discriminator checkpoints), Redis last. The run folder is resumable with ``--resume``.

**Supervision.** A role that dies is restarted, as compose's restart policy or a k8s Deployment would:
the learner with ``--out RUN --resume-existing`` (its checkpoint, or the run started again when it died
before the first one), the discriminator from ``discriminator.pt``, the replay on its port, an actor with
a fresh id (and so a fresh seed). Each role gets ``cluster.restart_budget`` restarts, the first after
``cluster.restart_backoff_seconds``, doubling, capped at 30 s; restarts are counted in Redis (``cluster
status`` shows them). When a role's budget is spent the cluster stops, with one line naming the role, its
exit code and the last line of its log. Every running cluster is listed in the registry folder
(``$AMPRL_STATE_DIR/clusters``), so ``cluster status`` with no argument finds it.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import grpc
from redis import exceptions as redis_errors

from amprl.config import Config
from amprl.errors import AmprlError
from amprl.run_folder import check_new_run_folder, clear_run_files
from amprl.seeds import cluster_actor_seed
from cluster.rpc import channel, wait_healthy
from cluster.store import Store, redact

RUN_ID_FILE = "cluster.json"
BACKOFF_CAP_SECONDS = 30.0
TARGETS_FILE = "prometheus_targets.json"  # Prometheus file_sd: every role's /metrics address


def die_with_parent() -> None:
    """In a child (``preexec_fn``): SIGTERM it when the process that started it dies, even by SIGKILL, so
    no role outlives its launcher (Linux ``PR_SET_PDEATHSIG``; elsewhere a no-op). The roles run in
    their own sessions, so a terminal's Ctrl-C reaches only the launcher, which stops them in order."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # 1 = PR_SET_PDEATHSIG


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def start_redis(log_dir: Path) -> tuple[subprocess.Popen, str]:
    exe = shutil.which("redis-server")
    if exe is None:
        raise AmprlError("no cluster.redis_url given and no redis-server on PATH: install Redis (apt-get install "
                         "redis-server) or pass --redis-url redis://HOST:PORT")
    port = free_port()
    proc = subprocess.Popen([exe, "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"],
                            stdout=open(log_dir / "redis.log", "w"), stderr=subprocess.STDOUT,
                            start_new_session=True,  # a Ctrl-C must not stop Redis before the learner checkpoints
                            preexec_fn=die_with_parent)
    url = f"redis://127.0.0.1:{port}/0"
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            Store(url, "probe")
            return proc, url
        except AmprlError:
            time.sleep(0.05)
    proc.kill()
    raise AmprlError(f"redis-server did not start on port {port} (see {log_dir / 'redis.log'})")


class Cluster:
    """The processes of one local cluster, started and stopped in order."""

    def __init__(self, cfg: Config, run_dir: Path, overrides: list[str], config_file: Path | None, resume: bool,
                 overwrite: bool, redis_url: str | None, actors: int, device: str = "cpu", echo=print, spawner=None):
        self.cfg, self.run_dir, self.resume, self.echo = cfg, run_dir, resume, echo
        self.overrides, self.config_file, self.overwrite, self.device = overrides, config_file, overwrite, device
        self.actors = actors
        self.redis_url = redis_url
        self.procs: dict[str, subprocess.Popen] = {}
        self.redis: subprocess.Popen | None = None
        self.log_dir = run_dir / "logs"
        self.run_id = self._run_id()
        c = cfg.cluster
        self.host = c.host
        self.ports = {role: (getattr(c, f"{role}_port") or free_port(c.host)) for role in ("replay", "learner", "discriminator")}
        self.replay_address = f"{c.host}:{self.ports['replay']}"
        self.spawner = spawner  # None: local processes; else cluster.ray_launcher.RaySpawner
        self.hosts: dict[str, str] = {}  # where each role listens
        self.restart_cmds: dict[str, list[str]] = {}  # how each role is started again
        self.restarts: dict[str, int] = {}
        self.due: dict[str, float] = {}  # role → monotonic time of its scheduled restart
        self.stopping = False

    def _run_id(self) -> str:
        saved = self.run_dir / RUN_ID_FILE
        if self.resume and saved.exists():
            return json.loads(saved.read_text())["run_id"]
        return f"{self.run_dir.name.replace(':', '-')}-{uuid.uuid4().hex[:8]}"

    def _cmd(self, role: str, *extra) -> list[str]:
        return [sys.executable, "-m", "amprl.cli.main", role, "--redis-url", self.redis_url, "--run-id", self.run_id,
                "--metrics-port", "0", *extra]

    def write_targets(self) -> list[str]:
        """Write the file_sd targets of every live role's metrics endpoint (Prometheus re-reads it)."""
        store = Store(self.redis_url, self.run_id)
        addrs = [i["metrics"] for i in store.roles().values() if i.get("metrics")]
        addrs += [a["metrics"] for a in store.live_actors().values() if a.get("metrics")]
        groups = [{"targets": sorted(set(addrs)), "labels": {"job": "amprl"}}]
        tmp = self.run_dir / (TARGETS_FILE + ".tmp")
        tmp.write_text(json.dumps(groups, indent=1))
        os.replace(tmp, self.run_dir / TARGETS_FILE)
        return groups[0]["targets"]

    def _place(self, name: str):
        """(Ray runner or None, the host the role will listen on)."""
        return (None, self.host) if self.spawner is None else self.spawner.place(name)

    def _spawn(self, name: str, cmd: list[str], placed=None) -> subprocess.Popen:
        runner, host = placed or self._place(name)
        if runner is None:
            out = open(self.log_dir / f"{name}.log", "a")
            p = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
                                 preexec_fn=die_with_parent, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        else:  # on a Ray node: bind that node's address
            p = self.spawner.start(runner, host, [*cmd, "--host", host], str(self.log_dir / f"{name}.log"),
                                   {"PYTHONUNBUFFERED": "1"})
        self.procs[name] = p
        self.hosts[name] = host
        self.restart_cmds.setdefault(name, cmd)  # (the learner and the actors set theirs before)
        return p

    def up(self) -> None:
        try:
            self._up()
        except KeyboardInterrupt:
            self.echo("interrupted while starting; stopping what was started")
            raise

    def _up(self) -> None:
        if not self.resume:
            check_new_run_folder(self.run_dir, self.overwrite)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if self.overwrite and not self.resume:
            clear_run_files(self.run_dir)
            shutil.rmtree(self.log_dir, ignore_errors=True)
        self.log_dir.mkdir(exist_ok=True)
        if self.redis_url is None:
            self.redis, self.redis_url = start_redis(self.log_dir)
        (self.run_dir / RUN_ID_FILE).write_text(json.dumps({"run_id": self.run_id, "redis_url": redact(self.redis_url)}))
        learner = ["--out", str(self.run_dir), "--replay", self.replay_address, "--port", str(self.ports["learner"]),
                   "--device", self.device]
        if self.resume:
            learner = ["--resume", str(self.run_dir), *learner[2:]]
        else:  # (an old run was already cleared above when overwriting)
            learner += [*(["--config", str(self.config_file)] if self.config_file else []),
                        *[a for s in self.overrides for a in ("--set", s)]]
        replay = self._place("replay")  # first: the learner and the others are told its address
        self.replay_address = f"{replay[1]}:{self.ports['replay']}"
        learner[learner.index("--replay") + 1] = self.replay_address
        self._spawn("learner", self._cmd("learner", *learner))
        # a restarted learner continues from its checkpoint, or starts the run again if it died before the first
        self.restart_cmds["learner"] = self._cmd(
            "learner", "--out", str(self.run_dir), "--resume-existing",
            *learner[learner.index("--replay"):learner.index("--device") + 2],
            *(["--config", str(self.config_file)] if self.config_file and not self.resume else []),
            *[a for s in self.overrides for a in ("--set", s)])
        self._wait("learner", self.ports["learner"])
        self._spawn("replay", self._cmd("replay", "--port", str(self.ports["replay"])), placed=replay)
        self._wait("replay", self.ports["replay"])
        if self.cfg.amp.updates_per_iteration > 0:
            self._spawn("discriminator", self._cmd("discriminator", "--replay", self.replay_address, "--port",
                                                   str(self.ports["discriminator"]), "--device", self.device))
            self._wait("discriminator", self.ports["discriminator"])
        register(self)
        for i in range(self.actors):
            self.add_actor(i)
        self.echo(f"cluster up: run {self.run_id}, folder {self.run_dir}")
        self.echo(f"  redis          {redact(self.redis_url)}")
        for role in ("learner", "replay", "discriminator"):
            if role in self.procs:
                self.echo(f"  {role:14s} {self.hosts[role]}:{self.ports[role]}  (pid {self.procs[role].pid}"
                          f"{', on Ray' if self.spawner else ''})")
        self.echo(f"  actors         {self.actors} × {self.cfg.cluster.actor_num_envs or max(1, self.cfg.env.num_envs // self.actors)} envs")
        self.echo(f"  logs           {self.log_dir}")
        self.echo(f"  metrics        {self.run_dir / TARGETS_FILE}  (Prometheus file_sd; deploy/prometheus/local.yml)")

    def add_actor(self, i: int) -> subprocess.Popen:
        # restarted without --seed: its seed then derives from its fresh id (not its predecessor's stream again)
        self.restart_cmds[f"actor-{i}"] = self._cmd("actor", "--replay", self.replay_address)
        return self._spawn(f"actor-{i}", self._cmd("actor", "--replay", self.replay_address, "--seed",
                                                   str(cluster_actor_seed(self.cfg.train.seed, i))))

    def _wait(self, role: str, port: int, timeout: float = 120.0) -> None:
        deadline = time.monotonic() + timeout
        ch = channel(self.cfg.cluster, f"{self.hosts.get(role, self.host)}:{port}")
        while time.monotonic() < deadline:
            if self.procs[role].poll() is not None:
                raise AmprlError(f"{role} exited with code {self.procs[role].returncode} at start: "
                                 f"{tail(self.log_dir / f'{role}.log')}")
            try:
                wait_healthy(ch, timeout=1.0)
                return
            except AmprlError:
                continue
        raise AmprlError(f"{role} not healthy after {timeout:.0f} s (see {self.log_dir / f'{role}.log'})")

    def wait_learner(self) -> int:
        """Supervise every role until the learner finishes (exit 0: max samples, or Ctrl-C forwarded to it).
        A role that dies is restarted within its budget (see the module docstring); its exit code, 0 when
        the learner finished. Raises AmprlError when a role's restart budget is spent."""
        last_targets = 0.0
        try:
            while True:
                if time.monotonic() - last_targets > 2.0:
                    last_targets = time.monotonic()
                    try:
                        self.write_targets()
                    except (AmprlError, OSError, redis_errors.RedisError) as e:
                        self.echo(f"warning: cannot refresh {TARGETS_FILE}: {e}")
                for name, p in list(self.procs.items()):
                    code = p.poll()
                    if code is None:
                        continue
                    if name == "learner" and code == 0:
                        return 0
                    self._died(name, code, getattr(p, "lost_reason", None))
                for name, at in list(self.due.items()):
                    if time.monotonic() >= at:
                        del self.due[name]
                        self._spawn(name, self.restart_cmds[name])
                        self.echo(f"restarted {name} (restart {self.restarts[name]} of {self.cfg.cluster.restart_budget},"
                                  f" pid {self.procs[name].pid})")
                time.sleep(0.25)
        except KeyboardInterrupt:
            self.stopping = True
            learner = self.procs.get("learner")
            if learner is None or learner.poll() is not None:
                self.echo("Ctrl-C: stopping the cluster (the learner was not running; its checkpoint stands)")
                return 0
            self.echo("Ctrl-C: the learner finishes its iteration and checkpoints; then the cluster stops")
            learner.send_signal(signal.SIGINT)
            learner.wait()
            return learner.returncode

    def _died(self, name: str, code: int, lost_reason: str | None = None) -> None:
        """``name`` exited with ``code``: schedule its restart, or stop the cluster when its budget is spent."""
        del self.procs[name]
        why = lost_reason or f"exit code {code}"
        last = tail(self.log_dir / f"{name}.log")
        n = self.restarts.get(name, 0) + 1
        budget = self.cfg.cluster.restart_budget
        if n > budget:
            raise AmprlError(f"{name} exited ({why}) and its restart budget ({budget}) is spent: the cluster stops; "
                             f"last log line: {last}")
        self.restarts[name] = n
        delay = min(self.cfg.cluster.restart_backoff_seconds * 2 ** (n - 1), BACKOFF_CAP_SECONDS)
        self.due[name] = time.monotonic() + delay
        try:
            Store(self.redis_url, self.run_id).count_restart(name, why)
        except (AmprlError, redis_errors.RedisError) as e:
            self.echo(f"warning: restart of {name} not counted in Redis ({e})")
        self.echo(f"{name} exited ({why}): {last}; restarting it in {delay:.1f} s (restart {n} of {budget})")

    def down(self) -> None:
        order = [n for n in self.procs if n.startswith("actor")] + ["discriminator", "replay", "learner"]
        for name in order:
            p = self.procs.get(name)
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for name in order:
            p = self.procs.get(name)
            if p is not None:
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        if self.redis is not None:
            self.redis.terminate()
            self.redis.wait(timeout=10)
        unregister(self.run_id)


def tail(path: Path, lines: int = 1) -> str:
    try:
        text = [x for x in path.read_text().splitlines() if x.strip()]
    except OSError:
        return "(no log)"
    return " | ".join(text[-lines:]) if text else "(empty log)"


def cluster_status(store: Store, timeout: float = 5.0) -> dict:
    """Health, versions, lag, throughput, queue sizes and live actors of a running cluster."""
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    from amprl.v1 import amprl_pb2 as pb
    from amprl.v1 import amprl_pb2_grpc as pb_grpc

    cfg, run_dir = store.get_config()
    out: dict = {"run_id": store.run_id, "run_dir": run_dir, "roles": {}}
    for role, info in sorted(store.roles().items()):
        addr = info.get("address")
        entry = {"address": addr, "pid": info.get("pid"), "host": info.get("host"), "metrics": info.get("metrics")}
        try:
            ch = channel(cfg.cluster, addr)
            r = health_pb2_grpc.HealthStub(ch).Check(health_pb2.HealthCheckRequest(), timeout=timeout, wait_for_ready=True)
            entry["health"] = health_pb2.HealthCheckResponse.ServingStatus.Name(r.status)
            if role == "replay":
                i = pb_grpc.ReplayStub(ch).Info(pb.InfoRequest(), timeout=timeout, wait_for_ready=True)
                entry["info"] = {f.name: getattr(i, f.name) for f in pb.InfoResponse.DESCRIPTOR.fields
                                 if f.name != "learner_version"}
                entry["info"]["learner_version"] = [i.learner_version.incarnation, i.learner_version.updates]
            else:
                s = pb_grpc.StatusStub(ch).Get(pb.StatusRequest(), timeout=timeout, wait_for_ready=True)
                entry.update(version=[s.version.incarnation, s.version.updates], samples=s.samples,
                             samples_per_second=round(s.samples_per_second, 1))
        except grpc.RpcError as e:
            entry["health"] = f"unreachable ({e.code().name}: {e.details()})"
        out["roles"][role] = entry
    out["actors"] = store.live_actors()
    out["restarts"] = store.restarts()
    for kind in ("policy", "disc"):
        head = store.latest(kind)
        out[f"{kind}_version"] = None if head is None else [head["incarnation"], head["updates"]]
    return out


# ---------------------------------------------------------------------------------------- registry
def registry_dir() -> Path:
    """Where running clusters of this user are listed (``$AMPRL_STATE_DIR/clusters``)."""
    base = os.environ.get("AMPRL_STATE_DIR") or os.path.join(os.environ.get("XDG_STATE_HOME") or
                                                             os.path.expanduser("~/.local/state"), "amprl")
    return Path(base) / "clusters"


def register(cl: "Cluster") -> None:
    d = registry_dir()
    d.mkdir(parents=True, exist_ok=True)
    entry = {"run_id": cl.run_id, "run_dir": str(cl.run_dir.resolve()), "redis_url": redact(cl.redis_url),
             "pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
    tmp = d / f".{cl.run_id}.tmp"
    tmp.write_text(json.dumps(entry))
    os.replace(tmp, d / f"{cl.run_id}.json")


def unregister(run_id: str) -> None:
    (registry_dir() / f"{run_id}.json").unlink(missing_ok=True)


def running_clusters() -> list[dict]:
    """Registry entries whose launcher is alive (entries of dead launchers are removed), newest first."""
    out = []
    d = registry_dir()
    for f in d.glob("*.json") if d.is_dir() else []:
        try:
            e = json.loads(f.read_text())
            os.kill(int(e["pid"]), 0)
        except ProcessLookupError:
            f.unlink(missing_ok=True)
            continue
        except (OSError, ValueError, KeyError):
            continue
        out.append(e)
    return sorted(out, key=lambda e: -e["started"])
