"""Benchmarks of the distributed service, each side by side in one run (results: docs/experiments/cluster.md).

    python bench/cluster.py throughput [--samples N] [--actors 1 2 4]
        samples/s of `amprl train` vs `amprl cluster up` with 1, 2, 4 actors, same config, same box
        (steady state: from the 3rd metrics row to the last, by the rows' wall_time);
        per-role CPU seconds (from /proc) and the policy-lag histogram of each cluster run
    python bench/cluster.py ingest [--seconds S] [--streams K] [--baseline COMMIT]
        replay ingest of real segments over K Insert streams, drained by SamplePPO, vs one actor's
        measured collection rate; side by side: the compact and the full wire format on this tree's
        replay, and (--baseline) the full format on the replay of COMMIT (a git worktree of it, made
        under --out): bytes per transition on the wire, replay CPU per transition, ingest ratio
    python bench/cluster.py latency [--n N]
        weight publish → applied latency (Redis SET + PUBLISH → subscriber GET + load_state_dict)
        for the default policy's state dict, p50 / p99
    python bench/cluster.py learning [--samples N]
        the walk learning benchmark through `cluster up` next to `amprl train`, both evaluated with
        `amprl eval` (fixed sample budget: the result does not depend on wall-clock speed)

Every command prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
CLI = [sys.executable, "-m", "amprl.cli.main"]
ANY_PORT = ["--set", "cluster.replay_port=0", "--set", "cluster.learner_port=0", "--set", "cluster.discriminator_port=0"]


def rows(run: Path) -> list[dict]:
    return [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x.strip()]


def steady_rate(run: Path, skip: int = 2) -> float:
    r = rows(run)
    a, b = r[skip], r[-1]
    return (b["samples"] - a["samples"]) / (b["wall_time"] - a["wall_time"])


def cpu_seconds(pid: int) -> float:
    """user + system CPU seconds of a process and its waited-for children (from /proc)."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    tick = os.sysconf("SC_CLK_TCK")
    return sum(int(x) for x in f[11:15]) / tick


def throughput(a) -> dict:
    out = {"samples": a.samples, "config": a.set}
    tmp = Path(a.out)
    tmp.mkdir(parents=True, exist_ok=True)
    sets = [x for s in a.set for x in ("--set", s)]
    run = tmp / "embedded"
    subprocess.run([*CLI, "train", "--out", str(run), "--overwrite", "--max-samples", str(a.samples), *sets], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    out["embedded_samples_per_s"] = round(steady_rate(run), 1)
    for n in a.actors:
        run = tmp / f"cluster-{n}"
        p = subprocess.Popen([*CLI, "cluster", "up", "--actors", str(n), "--out", str(run), "--overwrite", "--max-samples",
                              str(a.samples), *sets, *ANY_PORT], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        cpu: dict[str, float] = {}
        while p.poll() is None:  # sample the roles' CPU time while they live
            for pid, role in _children(p.pid):
                cpu[role] = max(cpu.get(role, 0.0), cpu_seconds(pid))
            time.sleep(1.0)
        if p.returncode != 0:
            raise SystemExit(f"cluster up with {n} actors failed:\n{p.stderr.read()}")
        r = rows(run)
        lag = np.sum([np.pad(m["policy_lag_counts"], (0, 4))[:4] for m in r], axis=0)
        out[f"cluster_{n}_actors_samples_per_s"] = round(steady_rate(run), 1)
        out[f"cluster_{n}_actors_ratio"] = round(out[f"cluster_{n}_actors_samples_per_s"] / out["embedded_samples_per_s"], 3)
        out[f"cluster_{n}_actors_cpu_seconds"] = {k: round(v, 1) for k, v in sorted(cpu.items())}
        out[f"cluster_{n}_actors_policy_lag_hist"] = lag.tolist()
        out[f"cluster_{n}_actors_stale_dropped_segments"] = int(sum(m["stale_dropped_segments"] for m in r))
    return out


def _children(pid: int) -> list[tuple[int, str]]:
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if ppid != pid:
            continue
        args = [c.decode() for c in cmd if c]
        role = next((x for x in ("learner", "replay", "discriminator", "actor") if x in args), None)
        if role is None and any("redis-server" in x for x in args):
            role = "redis"
        if role == "actor":
            role = f"actor-{d.name}"
        if role:
            out.append((int(d.name), role))
    return out


def _feed(address: str, cluster_cfg, messages: list[list[bytes]], actor: str, seconds: float) -> None:
    """One Insert stream (a process of its own): replay ``messages`` with this actor's id, for ``seconds``."""
    from amprl.v1 import amprl_pb2 as pb
    from amprl.v1 import amprl_pb2_grpc as pb_grpc
    from cluster.rpc import channel

    mine = []
    for m in messages:
        segs = [pb.Segment.FromString(b) for b in m]
        for x in segs:
            x.actor_id = actor
        mine.append(segs)
    deadline = time.monotonic() + seconds

    def reqs():
        seq = 0
        while time.monotonic() < deadline:
            for m in mine:
                seq += 1
                yield pb.InsertRequest(actor_id=actor, seq_no=seq, segments=m, flush=True)

    try:
        for _ in pb_grpc.ReplayStub(channel(cluster_cfg, address)).Insert(reqs()):
            pass
    except Exception:  # the replay stops first at the end of the bench
        pass


def _drain(address: str, cluster_cfg, batch: int, seconds: float) -> None:
    """The learner's side (a process of its own): SamplePPO batches, parsed, as fast as they come."""
    import grpc

    from amprl.v1 import amprl_pb2 as pb
    from amprl.v1 import amprl_pb2_grpc as pb_grpc
    from cluster.rpc import channel

    stub = pb_grpc.ReplayStub(channel(cluster_cfg, address))
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            stub.SamplePPO(pb.SamplePPORequest(min_transitions=batch, max_policy_lag=0), timeout=2)
        except grpc.RpcError:
            pass


def ingest(a) -> dict:
    """The replay as its own process (`amprl replay`, as deployed), fed by ``--streams`` Insert streams
    in other processes and drained by a SamplePPO process; rates from the replay's own counters (Info).
    One row per variant, measured one after the other in this run."""
    import torch

    from actor.sender import pack
    from amprl.algo.rollout import collect_rollout
    from amprl.builder import build_env, build_models, model_dims
    from amprl.config import Config
    from cluster.wire import rollout_segments, segment_to_proto

    cfg = Config.load(overrides=["amp.updates_per_iteration=0", "cluster.queue_capacity_batches=8", *a.set])
    torch.set_num_threads(1)
    env = build_env(cfg, num_envs=cfg.env.num_envs)
    dims = model_dims(cfg, env.character)
    policy, _, _ = build_models(cfg, dims, env.motion_lib)
    obs, _ = env.reset(seed=0)
    collect_rollout(env, policy, obs, 8, torch.Generator().manual_seed(0), (0, 0))  # warm-up
    t0 = time.perf_counter()
    ro, _ = collect_rollout(env, policy, obs, cfg.train.steps_per_iteration, torch.Generator().manual_seed(0), (0, 0))
    actor_rate = ro.num_samples / (time.perf_counter() - t0)  # measured alone, before the replay starts
    segs = rollout_segments(ro, "bench")
    frame = dims.amp_obs_dim // cfg.env.num_amp_obs_steps
    encode = lambda fd: [[m.SerializeToString() for m in msg]  # noqa: E731
                         for msg in pack([segment_to_proto(x, fd) for x in segs], cfg.cluster.message_bytes)]
    variants = [("compact", None, encode(frame)), ("full", None, encode(None))]
    if a.baseline:
        variants.append((f"full @ {a.baseline}", baseline_tree(a.baseline, Path(a.out)), encode(None)))
    rows = []
    for name, tree, wire in variants:
        row = _ingest_one(a, cfg, wire, tree, actor_rate)
        row["transitions_per_message"] = sum(1 for _ in wire[0]) * cfg.train.steps_per_iteration
        row["bytes_per_transition"] = round(row["message_bytes"] / row["transitions_per_message"])
        rows.append({"variant": name, **row})
        print(json.dumps(rows[-1]), file=sys.stderr)
    return {"streams": a.streams, "one_actor_transitions_per_s": round(actor_rate), "variants": rows}


def baseline_tree(commit: str, out: Path) -> Path:
    """A git worktree of ``commit`` (reused when it is there): the replay of "today's code"."""
    sha = subprocess.run(["git", "rev-parse", "--short", commit], cwd=REPO, capture_output=True, text=True,
                         check=True).stdout.strip()
    tree = out / f"baseline-{sha}"
    if not tree.exists():
        out.mkdir(parents=True, exist_ok=True)
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), sha], cwd=REPO, check=True,
                       capture_output=True)
    return tree


def _ingest_one(a, cfg, wire: list[list[bytes]], tree: Path | None, actor_rate: float) -> dict:
    import multiprocessing

    from amprl.v1 import amprl_pb2 as pb
    from amprl.v1 import amprl_pb2_grpc as pb_grpc
    from cluster.rpc import channel
    from cluster.store import Store

    store = Store(a.redis_url, f"bench-{uuid.uuid4().hex[:8]}")
    env = {**os.environ, **({"PYTHONPATH": str(tree)} if tree else {})}
    config = cfg.model_dump(mode="json")
    if tree is not None:  # an older amprl refuses keys it does not know: give it the ones it has
        known = json.loads(subprocess.run([sys.executable, "-c", "import json; from amprl.config import Config; "
                                           "print(json.dumps(Config().model_dump(mode='json')))"], cwd=tree, env=env,
                                          capture_output=True, text=True, check=True).stdout)
        config = {sec: {k: v for k, v in vals.items() if k in known.get(sec, {})} for sec, vals in config.items()}
    store.r.set(store.key("config"), json.dumps({"config": config, "run_dir": str(Path(a.out) / "ingest")}))
    replay = subprocess.Popen([*CLI, "replay", "--redis-url", a.redis_url, "--run-id", store.run_id, "--port", "0"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tree or REPO, env=env)
    try:
        for _ in range(300):
            address = store.roles().get("replay", {}).get("address")
            if address:
                break
            time.sleep(0.1)
        else:
            raise RuntimeError("the replay did not register within 30 s")
        info = pb_grpc.ReplayStub(channel(cfg.cluster, address)).Info
        span = a.seconds + 3.0
        mp = multiprocessing.get_context("spawn")
        procs = [mp.Process(target=_drain, args=(address, cfg.cluster, cfg.train.steps_per_iteration * cfg.env.num_envs, span))]
        procs += [mp.Process(target=_feed, args=(address, cfg.cluster, wire, f"bench-{k}", span)) for k in range(a.streams)]
        for p in procs:
            p.start()
        time.sleep(2.0)  # streams connected, queue in steady state
        r0, t0, cpu0 = info(pb.InfoRequest(), timeout=5), time.perf_counter(), cpu_seconds(replay.pid)
        time.sleep(a.seconds)
        r1, dt, cpu1 = info(pb.InfoRequest(), timeout=5), time.perf_counter() - t0, cpu_seconds(replay.pid)
        deadline = time.monotonic() + 5.0  # feeders blocked on a full queue at the end never finish by themselves
        for p in procs:
            p.join(timeout=max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.terminate()
                p.join()
    finally:
        replay.send_signal(signal.SIGTERM)
        replay.wait(timeout=30)
        store.clear_run()
    ins = (r1.inserted_transitions_total - r0.inserted_transitions_total) / dt
    con = (r1.consumed_transitions_total - r0.consumed_transitions_total) / dt
    msg_bytes = float(np.mean([sum(len(b) for b in m) for m in wire]))
    cpu_us = 1e6 * (cpu1 - cpu0) / max(ins * dt, 1)
    return {"message_bytes": round(msg_bytes), "segments_per_message": len(wire[0]),
            # what one replay core could take: the feeders share this box's cores with it, so the measured
            # rate is bounded by them; the replay's CPU per transition is not
            "capacity_per_replay_core_vs_one_actor": round(1e6 / max(cpu_us, 1e-9) / actor_rate, 1),
            "inserted_transitions_per_s": round(ins), "consumed_transitions_per_s": round(con),
            "replay_cpu_seconds_per_second": round((cpu1 - cpu0) / dt, 2),
            "replay_cpu_us_per_transition": round(cpu_us, 1),
            "ingest_vs_one_actor": round(ins / actor_rate, 1)}


def latency(a) -> dict:
    from amprl.builder import build_models, build_motion_library, model_dims
    from amprl.config import Config
    from cluster.store import Store

    cfg = Config()
    lib = build_motion_library(cfg)
    policy, _, _ = build_models(cfg, model_dims(cfg, lib.character), lib)
    replica, _, _ = build_models(cfg, model_dims(cfg, lib.character), lib)
    store = Store(a.redis_url, f"bench-{uuid.uuid4().hex[:8]}")
    sub = Store(a.redis_url, store.run_id)
    ps = sub.subscribe("policy")
    lat = []
    ready = threading.Event()

    def apply():
        ready.set()
        while len(lat) < a.n:
            msg = ps.get_message(timeout=5)
            if msg is None:
                continue
            head = json.loads(msg["data"])
            state = sub.fetch(head)
            replica.load_state_dict(state)
            lat.append(time.time() - head["published_at"])

    t = threading.Thread(target=apply, daemon=True)
    t.start()
    ready.wait()
    time.sleep(0.5)
    size = 0
    for i in range(a.n):
        head = store.publish("policy", (0, i), policy.state_dict())
        size = head["bytes"]
        time.sleep(0.02)
    t.join(timeout=30)
    store.clear_run()
    ms = np.array(lat) * 1000
    return {"n": len(lat), "blob_bytes": size, "p50_ms": round(float(np.percentile(ms, 50)), 2),
            "p99_ms": round(float(np.percentile(ms, 99)), 2), "max_ms": round(float(ms.max()), 2)}


def learning(a) -> dict:
    """Per seed: `amprl train`, then `cluster up`, each evaluated; partial results are written to
    ``OUT/learning.json`` after every run, so a stopped benchmark keeps what it measured."""
    fixtures = Path(os.environ.get("AMPRL_FIXTURES", REPO.parent / "shared" / "fixtures"))
    clip = fixtures / "deepmimic" / "motions" / "humanoid3d_walk.txt"
    tmp = Path(a.out)
    tmp.mkdir(parents=True, exist_ok=True)
    out = {"samples": a.samples, "clip": clip.name, "actors": a.actors[0], "seeds": a.seeds, "runs": {}}
    for seed in a.seeds:
        sets = ["--set", f'motion.clips=["{clip}"]', "--set", f"train.seed={seed}", *[x for s in a.set for x in ("--set", s)]]
        for name in a.only or ("embedded", "cluster"):
            run = tmp / f"{name}-seed{seed}"
            t0 = time.time()
            cmd = ([*CLI, "train", "--out", str(run)] if name == "embedded" else
                   [*CLI, "cluster", "up", "--actors", str(a.actors[0]), "--out", str(run), *ANY_PORT])
            subprocess.run([*cmd, "--overwrite", "--max-samples", str(a.samples), *sets], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            minutes = round((time.time() - t0) / 60, 1)
            r = subprocess.run([*CLI, "eval", str(run), "--json", "--episodes", str(a.episodes)], check=True,
                               capture_output=True, text=True)
            res = json.loads(r.stdout)
            last = rows(run)[-10:]
            res["train_style_reward_last10"] = round(float(np.mean([m["style_reward"] for m in last])), 3)
            res["minutes"] = minutes
            if name == "cluster":
                res["disc_version_behind_iteration"] = [m["iteration"] - 1 - m["disc_version"][1] for m in rows(run)]
                # D rounds (as reported in the rows) that sampled beyond their share of inserts: 0 = the embedded data
                res["disc_rounds_sampled_ahead"] = sum(m.get("disc_sample_ahead_transitions", 0) > 0 for m in rows(run))
            out["runs"][f"{name}-seed{seed}"] = res
            (tmp / "learning.json").write_text(json.dumps(out, indent=1))
    for name in a.only or ("embedded", "cluster"):
        got = [v for k, v in out["runs"].items() if k.startswith(name)]
        out[f"{name}_mean"] = {k: round(float(np.mean([g[k] for g in got])), 4) for k in got[0]
                               if isinstance(got[0][k], (int, float)) and not isinstance(got[0][k], bool)}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["throughput", "ingest", "latency", "learning"])
    ap.add_argument("--samples", type=int, default=200_000, help="samples per run (throughput, learning)")
    ap.add_argument("--actors", type=int, nargs="+", default=[1, 2, 4], help="actor counts (throughput); learning uses the first")
    ap.add_argument("--set", action="append", default=[], help="config override for every run")
    ap.add_argument("--out", default="/tmp/amprl-bench-cluster", help="where the run folders go")
    ap.add_argument("--seconds", type=float, default=10.0, help="ingest: measuring time")
    ap.add_argument("--streams", type=int, default=4, help="ingest: concurrent Insert streams")
    ap.add_argument("--baseline", help="ingest: also measure the replay of this commit (today's code), full format")
    ap.add_argument("--n", type=int, default=200, help="latency: publishes")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1234], help="learning: one embedded + one cluster run per seed")
    ap.add_argument("--episodes", type=int, default=16, help="learning: amprl eval episodes per run")
    ap.add_argument("--only", nargs="+", choices=["embedded", "cluster"], help="learning: run only these drivers")
    ap.add_argument("--redis-url", default=os.environ.get("AMPRL_TEST_REDIS_URL", "redis://127.0.0.1:6379/0"))
    a = ap.parse_args()
    res = {"throughput": throughput, "ingest": ingest, "latency": latency, "learning": learning}[a.what](a)
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.exit(main())
