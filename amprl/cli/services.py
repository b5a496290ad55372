"""``amprl replay | actor | learner | discriminator | cluster``: the distributed service's processes.

Every flag also reads an environment variable (shown in ``--help``), so compose files and
Kubernetes manifests configure the same commands with ``env``.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import typer

from amprl.cli.outputs import check_device, run_flag_overrides
from amprl.errors import AmprlError
from amprl.run_folder import run_config_path
from amprl.recipes import recipe_names

RECIPES = ", ".join(recipe_names())  # (listed in --help)

REDIS_HELP = "Redis URL, redis://[:password@]host:port/db (weights, heartbeats, the run registry)."
RUN_ID_HELP = "Run id: every Redis key of this run is under amprl:<run id>:."
REPLAY_HELP = "Address host:port of the replay service."
TOKEN_HELP = "File holding the bearer token every RPC must carry (overrides cluster.token_file)."
TLS_HELP = "PEM file (overrides cluster.tls_{}: TLS, mutual with --tls-ca)."

cluster_app = typer.Typer(help="A whole local cluster: start every role, or show a running one's state.",
                          no_args_is_help=True)


def _setup_logging() -> None:
    logging.basicConfig(level=os.environ.get("AMPRL_LOG_LEVEL", "INFO"), format="%(asctime)s %(levelname)s %(message)s")


def _store(redis_url: str | None, run_id: str):
    from cluster.store import Store

    if not redis_url:
        raise AmprlError("--redis-url (or AMPRL_REDIS_URL) is required")
    return Store(redis_url, run_id)


def _security(cfg, token_file, tls_cert, tls_key, tls_ca):
    updates = {k: v for k, v in (("token_file", token_file), ("tls_cert", tls_cert), ("tls_key", tls_key),
                                 ("tls_ca", tls_ca)) if v is not None}
    if updates:
        cfg.cluster = cfg.cluster.model_copy(update={k: str(v) for k, v in updates.items()})
    return cfg


# Shared options (typer needs a fresh Option object per parameter)
def _opt_redis():
    return typer.Option(None, "--redis-url", envvar="AMPRL_REDIS_URL", help=REDIS_HELP)


def _opt_run_id():
    return typer.Option(..., "--run-id", envvar="AMPRL_RUN_ID", help=RUN_ID_HELP)


def _opt_replay():
    return typer.Option("127.0.0.1:50051", "--replay", envvar="AMPRL_REPLAY_ADDRESS", help=REPLAY_HELP)


def _opt_token():
    return typer.Option(None, "--token-file", envvar="AMPRL_TOKEN_FILE", help=TOKEN_HELP)


def _opt_metrics():
    return typer.Option(None, "--metrics-port", envvar="AMPRL_METRICS_PORT", min=0, max=65535,
                        help="Serve Prometheus metrics on this port (0: any free port; default: none).")


def _opt_host():
    return typer.Option(None, "--host", envvar="AMPRL_HOST",
                        help="Interface the gRPC and metrics servers bind to (default: cluster.host; 0.0.0.0 in containers).")


def _opt_tls(which: str):
    return typer.Option(None, f"--tls-{which}", envvar=f"AMPRL_TLS_{which.upper()}", help=TLS_HELP.format(which))


def replay_cmd(
    redis_url: str = _opt_redis(), run_id: str = _opt_run_id(),
    port: int = typer.Option(None, "--port", envvar="AMPRL_PORT", help="gRPC port (default: cluster.replay_port)."),
    metrics_port: int = _opt_metrics(), host: str = _opt_host(),
    token_file: Path = _opt_token(), tls_cert: Path = _opt_tls("cert"), tls_key: Path = _opt_tls("key"),
    tls_ca: Path = _opt_tls("ca"),
):
    """The replay service: PPO queue + AMP table over gRPC (Insert, SamplePPO, SampleAMP, Info)."""
    from replay.server import serve

    _setup_logging()
    store = _store(redis_url, run_id)
    cfg, _ = store.get_config(timeout=120.0)
    serve(_security(cfg, token_file, tls_cert, tls_key, tls_ca), store, port, metrics_port=metrics_port, host=host)


def actor_env(cfg, backend: str | None, warp_device: str | None, warp_loop: str | None = None):
    """The run's config with this actor's own simulator (the learner and D never step an env)."""
    own = (("backend", backend), ("warp_device", warp_device), ("warp_loop", warp_loop))
    env = cfg.env.model_copy(update={k: v for k, v in own if v})
    return cfg.model_copy(update={"env": env})


def actor_cmd(
    redis_url: str = _opt_redis(), run_id: str = _opt_run_id(), replay: str = _opt_replay(),
    num_envs: int = typer.Option(None, "--num-envs", envvar="AMPRL_NUM_ENVS", help="Envs in this actor (default: cluster.actor_num_envs or env.num_envs / cluster.actors)."),
    seed: int = typer.Option(None, "--seed", envvar="AMPRL_SEED", help="Env and action seed (default: derived from "
                             "this actor's id, so replicas never share a stream; set it to reproduce one)."),
    backend: str = typer.Option(None, "--backend", envvar="AMPRL_ENV_BACKEND", help="Simulator of this actor: mujoco "
                                "or warp (default: the run's env.backend); a GPU actor is --backend warp "
                                "--warp-device cuda --num-envs 4096 beside CPU actors of the same run."),
    warp_device: str = typer.Option(None, "--warp-device", envvar="AMPRL_WARP_DEVICE",
                                    help="Warp device of a --backend warp actor (default: the run's env.warp_device)."),
    warp_loop: str = typer.Option(None, "--warp-loop", envvar="AMPRL_WARP_LOOP",
                                  help="Where a --backend warp actor computes observations, rewards and resets: device, "
                                       "host or auto (default: the run's env.warp_loop; auto = device on a GPU)."),
    metrics_port: int = _opt_metrics(), host: str = _opt_host(),
    token_file: Path = _opt_token(), tls_cert: Path = _opt_tls("cert"), tls_key: Path = _opt_tls("key"),
    tls_ca: Path = _opt_tls("ca"),
):
    """A stateless actor: MuJoCo rollouts with the newest policy, streamed to the replay. SIGTERM stops it
    within seconds in any state; a replay that refuses its token or TLS handshake ends it (exit code 2)."""
    from actor.service import Stopping, StopSignals, serve
    from amprl.telemetry import Telemetry

    _setup_logging()
    if num_envs is not None and num_envs < 1:
        raise AmprlError(f"--num-envs must be >= 1, got {num_envs}")
    if backend is not None and backend not in ("mujoco", "warp"):
        raise AmprlError(f"--backend must be mujoco or warp, got {backend!r}")
    if warp_loop is not None and warp_loop not in ("auto", "host", "device"):
        raise AmprlError(f"--warp-loop must be auto, host or device, got {warp_loop!r}")
    stops = StopSignals().install()  # first: a SIGTERM while waiting for Redis or the run's config ends it too
    try:
        store = _store(redis_url, run_id)
        cfg, _ = store.get_config(timeout=120.0)
        cfg = actor_env(cfg, backend, warp_device, warp_loop)
        tm = Telemetry("actor", run_id)
        if metrics_port is not None:
            tm.serve(metrics_port, host or cfg.cluster.host)
    except Stopping as e:
        print(f"actor stopped by {e} while starting", flush=True)
        return
    serve(store, replay, num_envs=num_envs, seed=seed, cfg=_security(cfg, token_file, tls_cert, tls_key, tls_ca),
          telemetry=tm, stops=stops)


def learner_cmd(
    redis_url: str = _opt_redis(), run_id: str = _opt_run_id(), replay: str = _opt_replay(),
    out: Path = typer.Option(None, "--out", "-o", envvar="AMPRL_RUN_DIR", help="Run folder to create."),
    resume: Path = typer.Option(None, "--resume", help="Run folder to continue from its checkpoint (incarnation + 1)."),
    resume_existing: bool = typer.Option(False, "--resume-existing", envvar="AMPRL_RESUME_EXISTING",
                                         help="With --out: continue the run there if it has a checkpoint, else start "
                                              "it, or start it again if this run id started it and died before its "
                                              "first checkpoint (for supervisors that restart the learner)."),
    config: Path = typer.Option(None, "--config", "-c", envvar="AMPRL_CONFIG", help="YAML file of config overrides, or a shipped recipe: " + RECIPES + "."),
    overrides: list[str] = typer.Option(None, "--set", envvar="AMPRL_SET", help="One config override section.key=value; repeatable (AMPRL_SET: space-separated)."),
    max_samples: int = typer.Option(None, "--max-samples", envvar="AMPRL_MAX_SAMPLES", help="Stop after this many env steps."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace a run already in --out."),
    device: str = typer.Option("cpu", "--device", envvar="AMPRL_DEVICE", help="cpu or cuda."),
    port: int = typer.Option(None, "--port", envvar="AMPRL_PORT", help="gRPC port (default: cluster.learner_port)."),
    metrics_port: int = _opt_metrics(), host: str = _opt_host(),
    token_file: Path = _opt_token(), tls_cert: Path = _opt_tls("cert"), tls_key: Path = _opt_tls("key"),
    tls_ca: Path = _opt_tls("ca"),
):
    """The learner: PPO on replayed batches, style reward from the newest D, policy weights to Redis."""
    from amprl.config import Config
    from learner.service import serve

    _setup_logging()
    check_device(device)
    sets = run_flag_overrides(overrides, max_samples=max_samples)
    if resume_existing:
        if out is None or resume is not None:
            raise AmprlError("--resume-existing goes with --out (not --resume)")
        from amprl.run_folder import CHECKPOINT

        if (out / CHECKPOINT).exists():
            resume, out, config = out, None, None  # continue it; its saved config wins over --config
    if resume is not None:
        if out or config:
            raise AmprlError("--resume continues a run with its saved config; only --set and --max-samples go with it")
        cfg, run_dir = Config.load_run(run_config_path(resume), sets), resume
    else:
        if out is None:
            raise AmprlError("--out (the run folder) is required unless --resume is given")
        cfg, run_dir = Config.load(config, sets), out
    cfg = _security(cfg, token_file, tls_cert, tls_key, tls_ca)
    store = _store(redis_url, run_id)
    serve(cfg, run_dir, store, replay, resume=resume is not None, overwrite=overwrite, device=device, port=port,
          metrics_port=metrics_port, host=host, restart=resume_existing)


def discriminator_cmd(
    redis_url: str = _opt_redis(), run_id: str = _opt_run_id(), replay: str = _opt_replay(),
    device: str = typer.Option("cpu", "--device", envvar="AMPRL_DEVICE", help="cpu or cuda."),
    port: int = typer.Option(None, "--port", envvar="AMPRL_PORT", help="gRPC port (default: cluster.discriminator_port)."),
    metrics_port: int = _opt_metrics(), host: str = _opt_host(),
    token_file: Path = _opt_token(), tls_cert: Path = _opt_tls("cert"), tls_key: Path = _opt_tls("key"),
    tls_ca: Path = _opt_tls("ca"),
):
    """The discriminator: D rounds on replayed policy features vs reference clips, D weights to Redis."""
    from discriminator.service import serve

    _setup_logging()
    check_device(device)
    store = _store(redis_url, run_id)
    cfg, _ = store.get_config(timeout=120.0)
    serve(store, replay, device=device, port=port, cfg=_security(cfg, token_file, tls_cert, tls_key, tls_ca),
          metrics_port=metrics_port, host=host)


def health_cmd(
    address: str = typer.Argument(..., help="host:port of an amprl gRPC server (replay, learner or discriminator)."),
    service: str = typer.Option("", "--service", help="Service name to check (default: the whole server)."),
    timeout: float = typer.Option(3.0, "--timeout", min=0.1, help="Seconds to wait for an answer."),
    tls_ca: Path = typer.Option(None, "--tls-ca", envvar="AMPRL_TLS_CA", help="PEM CA of a TLS server."),
):
    """Exit 0 when the server at ADDRESS answers grpc.health.v1 SERVING, else 1 (for container health checks
    and probes; health checks need no token)."""
    import grpc
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    from amprl.config import ClusterConfig
    from cluster.rpc import channel

    cfg = ClusterConfig(tls_ca=str(tls_ca) if tls_ca else None)
    try:
        r = health_pb2_grpc.HealthStub(channel(cfg, address, token="")).Check(
            health_pb2.HealthCheckRequest(service=service), timeout=timeout)
        status = health_pb2.HealthCheckResponse.ServingStatus.Name(r.status)
    except grpc.RpcError as e:
        status = f"unreachable ({e.code().name})"
    if status != "SERVING":
        typer.echo(f"{address}{'/' + service if service else ''}: {status}", err=True)
        raise typer.Exit(1)
    typer.echo(f"{address}: SERVING")


@cluster_app.command("up")
def cluster_up(
    motion: list[str] = typer.Option(None, "--motion", "-m", help="Clip files, folders or names (builtin:walk, deepmimic:walk); repeatable. Default: builtin:walk."),
    task: str = typer.Option(None, "--task", "-t", help="style, heading, location, dribble, strike, obstacles, or track (motion tracking, the paper's baseline) (default: style)."),
    actors: int = typer.Option(None, "--actors", help="Actor processes (default: cluster.actors = 2)."),
    max_samples: int = typer.Option(None, "--max-samples", help="Stop all roles cleanly after this many env steps."),
    seed: int = typer.Option(None, "--seed", help="Random seed of the run, >= 0 (default: train.seed = 0; actors derive theirs from it)."),
    out: Path = typer.Option(None, "--out", "-o", help="Run folder (default: runs/cluster-<time>)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out from its checkpoints."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace a run already in --out."),
    config: Path = typer.Option(None, "--config", "-c", help="YAML file of config overrides, or a shipped recipe: " + RECIPES + "."),
    overrides: list[str] = typer.Option(None, "--set", help="One config override section.key=value; repeatable."),
    redis_url: str = typer.Option(None, "--redis-url", envvar="AMPRL_REDIS_URL", help="Use this Redis (default: cluster.redis_url, else a redis-server child on a free port)."),
    device: str = typer.Option("cpu", "--device", help="Learner and discriminator device: cpu or cuda."),
    ray_address: str = typer.Option(None, "--ray", help="Place the roles on this Ray cluster (host:port of its head) instead of local processes."),
):
    """Start redis (if needed), learner, replay, discriminator and actors as local processes, restart any that
    dies (cluster.restart_budget), and stop at --max-samples or Ctrl-C."""
    import signal
    import time as _time

    from amprl.config import Config

    check_device(device)
    if resume and (motion or task or config or seed is not None):
        raise AmprlError("--resume continues a run with its saved clips, task and config; only --set, --max-samples "
                         "and --actors go with it")
    sets = run_flag_overrides(overrides, motion, task, seed, max_samples)  # the same flags as `amprl train`
    if actors is not None:
        if actors < 1:
            raise AmprlError(f"--actors must be >= 1, got {actors}")
        sets.append(f"cluster.actors={actors}")
    run_dir = out or Path("runs") / f"cluster-{_time.strftime('%Y%m%d-%H%M%S')}"
    cfg = Config.load_run(run_config_path(run_dir), sets) if resume else Config.load(config, sets)
    from cluster.launcher import Cluster  # (torch: seconds; the mistakes above are said before)

    spawner = None
    if ray_address:
        from cluster.ray_launcher import RaySpawner

        spawner = RaySpawner(ray_address, device)
    cl = Cluster(cfg, run_dir, sets, config, resume, overwrite, redis_url or cfg.cluster.redis_url, cfg.cluster.actors,
                 device, spawner=spawner)

    def on_term(*_):  # SIGTERM (e.g. from a supervisor) stops the cluster as cleanly as Ctrl-C
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    # Ctrl-C stops the cluster in order even where SIGINT arrived ignored (a shell's background job
    # without job control starts its children so, and Python then keeps ignoring it)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        cl.up()
        code = cl.wait_learner()
    finally:
        cl.down()
        if spawner is not None:
            spawner.close()
    print(f"cluster stopped (learner exit code {code}); run folder {run_dir}")
    print(f"  evaluate with: amprl eval {run_dir}    continue with: amprl cluster up --resume --out {run_dir}")
    if code not in (0, None):
        raise AmprlError(f"the learner failed (exit code {code}); see {run_dir / 'logs' / 'learner.log'}")


@cluster_app.command("status")
def cluster_status_cmd(
    redis_url: str = typer.Option(None, "--redis-url", envvar="AMPRL_REDIS_URL", help=REDIS_HELP),
    run_id: str = typer.Option(None, "--run-id", envvar="AMPRL_RUN_ID", help=RUN_ID_HELP + " Default: from --run's cluster.json."),
    run: Path = typer.Option(None, "--run", help="Run folder of a `cluster up` (its cluster.json names the run id)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
):
    """Each role's health, versions, policy lag, throughput, queue sizes, restarts and live actors. With no
    argument: every cluster `cluster up` runs on this machine (or says which run was the newest)."""
    from cluster.launcher import RUN_ID_FILE, running_clusters

    if run_id is not None and redis_url is not None:
        targets = [(run_id, redis_url, None)]
    elif run is not None:
        if not (run / RUN_ID_FILE).exists():
            raise AmprlError(f"--run {run}: no {RUN_ID_FILE} (not a folder made by `amprl cluster up`)")
        saved = json.loads((run / RUN_ID_FILE).read_text())
        targets = [(run_id or saved["run_id"], redis_url or saved["redis_url"], run / RUN_ID_FILE)]
    elif run_id is not None:
        raise AmprlError("--run-id needs --redis-url (or AMPRL_REDIS_URL); or give --run RUN, or nothing (the "
                         "clusters running here)")
    else:
        running = running_clusters()
        if not running:
            newest = max(Path("runs").glob(f"*/{RUN_ID_FILE}"), key=lambda p: p.stat().st_mtime, default=None)
            hint = f"; the newest cluster run here is {newest.parent} (stopped)" if newest else ""
            raise AmprlError(f"no cluster is running on this machine{hint}; pass --run RUN or --run-id and --redis-url")
        targets = [(e["run_id"], e["redis_url"], f"the registry entry of pid {e['pid']}") for e in running]
    for rid, url, where in targets:
        if "***" in url:
            raise AmprlError(f"{where}: the Redis URL has a password that is not saved; pass --redis-url")
        _print_status(rid, url, as_json)


def _print_status(run_id: str, redis_url: str, as_json: bool) -> None:
    import redis

    from cluster.launcher import cluster_status

    try:
        st = cluster_status(_store(redis_url, run_id))
    except redis.exceptions.RedisError as e:
        raise AmprlError(f"Redis: {e} (has the cluster stopped?)") from None
    if as_json:
        print(json.dumps(st, indent=1))
        return
    print(f"run {st['run_id']}  folder {st['run_dir']}  policy version {st['policy_version']}  D version {st['disc_version']}")
    for role, e in st["roles"].items():
        extra = ""
        if "info" in e:
            i = e["info"]
            extra = (f"queue {i['queue_transitions']:,}/{i['queue_capacity_transitions']:,} transitions, AMP table "
                     f"{i['amp_table_size']:,}, in {i['inserted_transitions_per_second']:,.0f}/s, out "
                     f"{i['consumed_transitions_per_second']:,.0f}/s, lag {i['mean_consumed_policy_lag']:.2f}, stale "
                     f"{i['stale_dropped_segments_total']}, dup {i['duplicate_messages_total']}, invalid "
                     f"{i['invalid_messages_total']}, lost {i['lost_transitions_total']}")
        elif "version" in e:
            extra = f"version {e['version']}, {e['samples']:,} samples, {e['samples_per_second']:,.0f}/s"
        metrics = f"  metrics {e['metrics']}" if e.get("metrics") else ""
        print(f"  {role:14s} {e['health']:10s} {e['address']}  {extra}{metrics}")
    for role, r in sorted(st["restarts"].items()):
        print(f"  restarts       {role}: {r['count']} (last: {r.get('reason', '?')})")
    print(f"  live actors    {len(st['actors'])}")
    for aid, a in sorted(st["actors"].items()):
        print(f"    {aid}  {a.get('num_envs')} envs on {a.get('backend', 'mujoco')}, {a.get('env_steps', 0):,} steps, "
              f"{a.get('steps_per_second', 0):,.0f}/s, policy {a.get('policy_version')}"
              + (f", metrics {a['metrics']}" if a.get("metrics") else ""))
