"""The GPU benchmark: one prepared script, under 5 minutes on one GPU.

    python bench/gpu.py                                  # on a GPU machine: 4,096 and 8,192 worlds on cuda
    python bench/gpu.py --device cpu --worlds 8 --steps 4 --iterations 2 --c-envs 4 \
        --learn-samples 512 --learn-envs 8                  # the CPU check (CI-sized)

Prints, side by side, for MuJoCo Warp on ``--device`` and for C MuJoCo on this machine's CPU cores:

1. sim-only physics steps/s (one physics step of one character = 1; Warp: every world at once,
   ``sim_substeps`` steps per control step as in training; C: one MjData per env, all cores through
   ``mujoco.rollout``);
2. env samples/s with the policy (``collect_rollout``: policy → PD targets → physics → observations,
   Φ, rewards; one sample = one control step of one character);
3. end-to-end ``amprl train`` samples/s (the embedded trainer's iterations: collect, score, D, PPO);

4. the learning check: walk to ``--learn-samples`` (10M) on the device, then ``amprl eval`` on the CPU
   (:func:`learning_check`), within ``--learn-seconds``;

plus the GPU's name and peak memory. Before timing each Warp size, the device loop (``env.warp_loop``,
the default on a GPU) is held to the host functions on the same state for ``--check-steps`` control
steps (``amprl.env.device_check``): on a GPU that is also its first correctness check. Writes ``--out`` (JSON) with every figure and the command.
Warp's kernels are compiled on first use (cached in ~/.cache/warp): the first, untimed iteration
of each measurement pays for it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from amprl.algo.rollout import collect_device_rollout, collect_rollout  # noqa: E402
from amprl.builder import build_env, build_models, model_dims  # noqa: E402
from amprl.config import Config  # noqa: E402
from amprl.env.device_loop import make_device_loop  # noqa: E402
from amprl.train import Trainer  # noqa: E402


def config(backend: str, device: str, n: int, steps: int, loop: str = "auto") -> Config:
    return Config.load(overrides=[f"env.backend={backend}", f"env.warp_device={device}", f"env.num_envs={n}",
                                  f"env.warp_loop={loop if backend == 'warp' else 'auto'}",
                                  f"train.steps_per_iteration={steps}", f"train.torch_threads={os.cpu_count() or 1}"])


def synchronize(device: str) -> None:
    if torch.device(device).type == "cuda":
        torch.cuda.synchronize()


def sim_only_warp(env, control_steps: int) -> float:
    """Physics steps/s of the Warp worlds alone (no host copies)."""
    wp, mjw = env.wp, env.mjw
    with wp.ScopedDevice(env.device):
        mjw.step2(env.m, env.d)  # (compiles)
        mjw.step1(env.m, env.d)
        wp.synchronize()
        t0 = time.perf_counter()
        for _ in range(control_steps * env.cfg.sim_substeps):
            mjw.step2(env.m, env.d)
            mjw.step1(env.m, env.d)
        wp.synchronize()
        dt = time.perf_counter() - t0
    return control_steps * env.cfg.sim_substeps * env.num_envs / dt


def sim_only_c(env, control_steps: int) -> float:
    """Physics steps/s of C MuJoCo on all cores (``mujoco.rollout``, one MjData per thread)."""
    import mujoco
    from mujoco import rollout

    n, k = env.num_envs, control_steps * env.cfg.sim_substeps
    threads = os.cpu_count() or 1
    datas = [mujoco.MjData(env.model) for _ in range(threads)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros((n, mujoco.mj_stateSize(env.model, spec)))
    for i in range(n):
        mujoco.mj_getState(env.model, env.datas[i], state[i], spec)
    ctrl = np.tile(env.datas[0].ctrl, (n, k, 1))
    with rollout.Rollout(nthread=threads) as r:
        r.rollout([env.model] * n, datas, state, ctrl[:, :1], nstep=1)  # (warm up the pool)
        t0 = time.perf_counter()
        r.rollout([env.model] * n, datas, state, ctrl, nstep=k)
        dt = time.perf_counter() - t0
    return n * k / dt


def env_rate(env, cfg: Config, steps: int, device: str = "cpu") -> tuple[float, str]:
    """(env samples/s with the policy on ``device``, the loop: ``device`` (env.warp_loop) or ``host``)."""
    torch.manual_seed(0)
    policy, _, _ = build_models(cfg, model_dims(cfg, env.character), env.motion_lib)
    policy.to(device)  # (train.rollout_policy=device: observations go to it, means come back)
    obs, _ = env.reset(seed=0)
    loop = make_device_loop(env, cfg, torch.device(device))
    if loop is None:
        gen = torch.Generator().manual_seed(0)
        collect = lambda o, n: collect_rollout(env, policy, o, n, gen, (0, 0))  # noqa: E731
    else:
        gen, obs = torch.Generator(device=loop.device).manual_seed(0), loop.observe()
        collect = lambda o, n: collect_device_rollout(loop, policy, o, n, gen, (0, 0))  # noqa: E731
    _, obs = collect(obs, 1)  # (compiles)
    synchronize(device)
    t0 = time.perf_counter()
    _, obs = collect(obs, steps)
    synchronize(device)
    return steps * env.num_envs / (time.perf_counter() - t0), "host" if loop is None else "device"


def check_device_loop(cfg: Config, device: str, steps: int) -> dict:
    """The device loop (heading task) held to the host functions on the same state for ``steps`` control steps (the GPU's
    first correctness check; amprl.env.device_check): the worst scaled errors (≤ 1 is within tolerance)."""
    from amprl.builder import mean_reference_action
    from amprl.env.device_check import HostCheck, worst

    cfg = cfg.model_copy(update={"task": cfg.task.model_copy(update={"name": "heading"})})  # (goals and a reward too)
    env = build_env(cfg)
    env.reset(seed=0)
    loop = make_device_loop(env, cfg, torch.device(device))
    if loop is None:
        return {}
    check = HostCheck(loop)
    mean = torch.as_tensor(mean_reference_action(env.motion_lib), dtype=torch.float32, device=loop.device)
    gen = torch.Generator(device=loop.device).manual_seed(0)
    errors = []
    for _ in range(steps):
        noise = torch.randn((env.num_envs, env.action_dim), generator=gen, device=loop.device)
        errors.append(check.step((mean + 0.3 * noise).clamp(-1, 1))[1])
    return worst(errors)


def train_rate(cfg: Config, iterations: int, out: Path, device: str = "cpu") -> float:
    tr = Trainer(cfg, out, device)
    tr.train_iteration()  # (compiles)
    t0 = time.perf_counter()
    for _ in range(iterations):
        tr.train_iteration()
    return iterations * cfg.train.steps_per_iteration * cfg.env.num_envs / (time.perf_counter() - t0)


def gpu_info() -> dict:
    if not torch.cuda.is_available():
        return {"gpu": None}
    return {"gpu": torch.cuda.get_device_name(0), "torch_peak_bytes": torch.cuda.max_memory_allocated(0),
            "device_used_bytes": torch.cuda.mem_get_info(0)[1] - torch.cuda.mem_get_info(0)[0]}


def learner_device(backend: str, device: str) -> str:
    return "cuda" if backend == "warp" and device.startswith("cuda") else "cpu"  # amprl train --device


def measure(backend: str, device: str, n: int, a) -> dict:
    cfg = config(backend, device, n, a.steps, a.loop)
    env = build_env(cfg)
    env.reset(seed=0)
    row = {"backend": backend, "device": device if backend == "warp" else "cpu", "envs": n}
    if backend == "warp" and a.check_steps:
        row["device_loop_check"] = check_device_loop(cfg, learner_device(backend, device), a.check_steps)
        if row["device_loop_check"]:
            print(f"warp {n} envs, device loop against the host functions over {a.check_steps} steps (<= 1 is within "
                  f"tolerance; mismatches should be 0): {row['device_loop_check']}", flush=True)
    row["sim_steps_per_s"] = (sim_only_warp if backend == "warp" else sim_only_c)(env, a.steps)
    env = build_env(cfg)
    learner = learner_device(backend, device)
    row["env_samples_per_s"], row["loop"] = env_rate(env, cfg, a.steps, learner)
    if row["loop"] == "device":  # the host loop beside it (observations, Φ, rewards and resets in numpy)
        host_loop = config(backend, device, n, a.steps, "host")
        row["env_host_loop_samples_per_s"], _ = env_rate(build_env(host_loop), host_loop, a.steps, learner)
    row["train_samples_per_s"] = train_rate(cfg, a.iterations, Path(a.tmp) / f"{backend}-{n}", learner)
    if learner != "cpu" and row["loop"] == "host":  # the other place for the env's policy (train.rollout_policy)
        host = cfg.model_copy(update={"train": cfg.train.model_copy(update={"rollout_policy": "host"})})
        row["train_host_policy_samples_per_s"] = train_rate(host, a.iterations, Path(a.tmp) / f"{backend}-{n}-h", learner)
    other = row.get("train_host_policy_samples_per_s")
    host_loop = row.get("env_host_loop_samples_per_s")
    print(f"{backend:6s} {row['device']:7s} {n:6d} envs, {row['loop']} loop: sim {row['sim_steps_per_s']:12,.0f} steps/s | env "
          f"{row['env_samples_per_s']:10,.0f} samples/s | train {row['train_samples_per_s']:10,.0f} samples/s"
          + (f" (policy on the host: {other:,.0f})" if other else "")
          + (f" | env on the host loop {host_loop:,.0f} samples/s" if host_loop else ""), flush=True)
    return row


def walk_clip() -> str:
    """The fixtures' walk where they are (``$AMPRL_FIXTURES``), else the built-in walk."""
    root = Path(os.environ.get("AMPRL_FIXTURES", REPO.parent / "shared" / "fixtures"))
    clip = root / "deepmimic" / "motions" / "humanoid3d_walk.txt"
    return str(clip) if clip.exists() else "builtin:walk"


def learning_check(a) -> dict:
    """Walk trained on ``--device`` (the device loop where it runs) to ``--learn-samples``, stopped by SIGTERM at
    ``--learn-seconds`` if it is not there yet (the trainer checkpoints and stops), then ``amprl eval`` on the CPU
    (C MuJoCo, 32 episodes). Per sample the recipe is the default's: PPO minibatches of 512 for 2 epochs and D
    seeing a quarter of each batch (amp.updates_per_iteration scaled with the batch); the batch is
    ``--learn-envs`` × 32 steps instead of 64 × 64."""
    import signal
    import subprocess

    run = Path(a.tmp) / "learn-walk"
    batch = a.learn_envs * 32
    sets = ["env.backend=warp", f"env.warp_device={a.device}", f"env.num_envs={a.learn_envs}",
            "train.steps_per_iteration=32", f"amp.updates_per_iteration={max(1, batch // 1024)}",
            f"train.torch_threads={os.cpu_count() or 1}"]
    cmd = [sys.executable, "-m", "amprl.cli.main", "train", "--out", str(run), "--overwrite", "--motion", walk_clip(),
           "--max-samples", str(a.learn_samples), "--device", learner_device("warp", a.device),
           *[x for s in sets for x in ("--set", s)]]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = proc.communicate(timeout=a.learn_seconds)
        stopped = False
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGTERM)  # (finishes its iteration, checkpoints)
        out, _ = proc.communicate(timeout=120)
        stopped = True
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"the learning check's amprl train failed ({proc.returncode}):\n{out[-2000:]}")
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x.strip()]
    ev = subprocess.run([sys.executable, "-m", "amprl.cli.main", "eval", str(run), "--json", "--episodes", "32"],
                        cwd=REPO, capture_output=True, text=True, check=True)
    result = {"command": " ".join(cmd), "samples": rows[-1]["samples"], "wall_seconds": wall,
              "stopped_at_deadline": stopped, "train_samples_per_s": rows[-1]["samples"] / wall,
              "last_style_reward": rows[-1]["style_reward"], "eval": json.loads(ev.stdout.strip().splitlines()[-1])}
    print(f"learning check: walk to {result['samples']:,} samples in {wall:.0f} s"
          f"{' (stopped at the deadline)' if stopped else ''}; eval on the CPU: pose error "
          f"{result['eval']['pose_error_m']:.3f} m, episode length {result['eval']['episode_length']:.0f}", flush=True)
    return result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cuda", help="Warp device (cuda, cuda:N, cpu)")
    ap.add_argument("--worlds", type=int, nargs="+", default=[4096, 8192], help="Warp batch sizes")
    ap.add_argument("--loop", default="auto", choices=["auto", "host", "device"],
                    help="env.warp_loop of the Warp rows (auto: the device loop on a GPU)")
    ap.add_argument("--check-steps", type=int, default=30, help="control steps of the device loop's check against "
                    "the host functions, per Warp size (0: none)")
    ap.add_argument("--c-envs", type=int, default=64, help="envs of the C backend (the CPU default config's)")
    ap.add_argument("--steps", type=int, default=32, help="control steps per measurement (and per iteration)")
    ap.add_argument("--iterations", type=int, default=3, help="timed amprl train iterations")
    ap.add_argument("--tmp", default="/tmp/amprl-gpu-bench", help="scratch run folders")
    ap.add_argument("--learn-samples", type=int, default=10_000_000, help="the learning check's budget: walk on "
                    "--device to this many samples, then amprl eval on the CPU (0: no learning check)")
    ap.add_argument("--learn-seconds", type=float, default=300, help="the learning check stops here if not done")
    ap.add_argument("--learn-envs", type=int, default=1024, help="envs (Warp worlds) of the learning check")
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "gpu" / "gpu.json"))
    a = ap.parse_args()
    rows = [measure("warp", a.device, n, a) for n in a.worlds] + [measure("mujoco", "cpu", a.c_envs, a)]
    doc = {"command": " ".join(sys.argv), "cpu_cores": os.cpu_count(), **gpu_info(), "rows": rows}
    if a.learn_samples > 0:
        doc["learning_check"] = learning_check(a)
    c = rows[-1]
    for r in rows[:-1]:
        sub = config("warp", a.device, r["envs"], a.steps).env.sim_substeps
        r["env_over_sim"] = r["env_samples_per_s"] / (r["sim_steps_per_s"] / sub)  # both in control steps
        r["train_vs_c"] = r["train_samples_per_s"] / c["train_samples_per_s"]
        print(f"warp {r['envs']} envs: env stepping = {r['env_over_sim']:.2f} of the sim-only control-step rate; "
              f"train = {r['train_vs_c']:.1f}x the C backend on {doc['cpu_cores']} cores")
    print(json.dumps({k: v for k, v in doc.items() if k != "rows"}))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(doc, indent=1))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
