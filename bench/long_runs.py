"""The long learning runs, queued per core, resumable, and recoverable on a fresh machine.

    python bench/long_runs.py status            # each queued suite: its curve points committed vs its targets
    python bench/long_runs.py start [--core N] [--deadline 13:40 [--rate 900]]
                                                # run each core's queue in the background (one process per core)
    python bench/long_runs.py start --core 0,1 --deadline 13:40 --rate 1200
                                                # the queue of runs that take both cores (one process for both)
    python bench/long_runs.py stop [--core N]   # SIGTERM the queue runners (the suites stop cleanly, resumable)
    python bench/long_runs.py stop --drain [--core N]   # let each runner finish its suite, then start no other

The queue is ``bench/long_runs.yaml`` (committed): per core, a list of ``bench/learning_suite.py`` invocations,
each with its ``--out`` under ``bench/results``. A runner works down its core's list in order: a suite whose
curves already hold every point is skipped; any other one is (re)started, and the suite itself resumes from its
run folders under ``$AMPRL_RUNS`` (pieces already trained are not redone). When the run folders are gone (a
fresh machine), a suite retrains from the start and rewrites its curve points as they come.

The code the runs use is frozen once per commit (``git archive`` into ``$AMPRL_STATE/code/<commit>``, stamped
with a COMMIT file the suite's tables cite), so editing the work tree does not change a run under way. Logs go
to ``$AMPRL_RUNS/long-runs-core<N>.log``. ``$AMPRL_STATE`` defaults to ``~/.local/state/amprl``.

A queue keyed by a group of cores (``"0,1"``) holds runs that each take the whole group (``--threads``: as many
torch threads, no overlap): for a run too long for one core in a session on a slow machine (a 10M humanoid run at
~900 samples/s per core). Plain ``start`` starts the one-core queues only; a group's runner is started by name and
is refused while a runner holds one of its cores, as a one-core runner is while a group's holds its core.

Where the run folders do not outlive the machine (a session that ends at a known time), ``--deadline`` makes
each runner start only a suite it expects to finish by then: the samples it still has to train (its budget per
run, less what its run folders already hold) at the core's rate (``--rate`` samples/s, else the rate the runner
measured on its last suite, and until then nothing is skipped; an entry's own ``rate:`` key, e.g. for a tracking
run, which trains no D, comes first), with ``FIT_MARGIN`` for the evaluations. A suite that would not fit is left
for later, said in the log, and the next one that fits runs instead.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
QUEUE = REPO / "bench" / "long_runs.yaml"
sys.path.append(str(REPO / "bench"))  # (after the packages: bench/cluster.py must not hide cluster/)
import learning_suite  # noqa: E402
import run_claims  # noqa: E402


def state_root() -> Path:
    return Path(os.environ.get("AMPRL_STATE", Path.home() / ".local" / "state" / "amprl"))


class QueueError(ValueError):
    """The queue file cannot be used (unreadable YAML, a wrong shape, an entry without --out): one line saying so."""


def cores_of(key: str) -> list[int]:
    """The cores a queue key names: ``"1"`` → [1], ``"0,1"`` → [0, 1]."""
    try:
        cores = [int(c) for c in str(key).split(",")]
    except ValueError:
        raise QueueError(f"{key!r} under 'cores' is not a core number or a group of them (e.g. 0,1)") from None
    if len(set(cores)) != len(cores) or min(cores) < 0:
        raise QueueError(f"{key!r} under 'cores': a group names distinct cores, each ≥ 0")
    return cores


def load_queue(path: Path = QUEUE) -> dict[str, list[dict]]:
    """``{core or group: [entry, ...]}`` (keys as ``"0"``, ``"0,1"``); an entry is ``{"name", "args"}`` with
    ``--out`` among its args."""
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        raise QueueError(f"{path}: cannot read the queue: {' '.join(str(err).split())}") from None
    out: dict[str, list[dict]] = {}
    cores = data.get("cores") if isinstance(data, dict) else None
    if not isinstance(cores, dict):
        raise QueueError(f"{path}: the queue needs a 'cores' mapping of core number to a list of entries")
    for core, entries in cores.items():
        try:
            core = ",".join(map(str, cores_of(core)))
        except QueueError as err:
            raise QueueError(f"{path}: {err}") from None
        for e in entries or []:
            if not isinstance(e, dict) or not isinstance(e.get("args"), list) or not e.get("name"):
                raise QueueError(f"{path}: core {core}: an entry needs a 'name' and a list of 'args', got {e!r}")
            if "--out" not in e["args"]:
                raise QueueError(f"{path}: queue entry {e.get('name')!r} has no --out")
            if "rate" in e and not (isinstance(e["rate"], (int, float)) and e["rate"] > 0):
                raise QueueError(f"{path}: queue entry {e['name']!r}: rate must be a positive number of samples/s")
        out[core] = entries or []
    return out


def reread_queue(path: Path, last: dict[str, list[dict]] | None) -> dict[str, list[dict]]:
    """The queue as a runner reads it between suites: a file that has become unusable (an edit half-made) is
    said in the log, and the runner goes on with the queue it read last rather than stopping its core."""
    try:
        return load_queue(path)
    except QueueError as err:
        if last is None:
            raise
        print(f"[{time.strftime('%F %T')}] {err}; going on with the queue as last read", flush=True)
        return last


def suite_args(entry: dict) -> argparse.Namespace:
    """A queued suite's arguments, read by the suite's own parser (bench/learning_suite.py)."""
    return learning_suite.build_parser().parse_args(entry["args"])


def run_names(a: argparse.Namespace) -> list[str]:
    return [learning_suite.run_name(clip, seed) for clip in a.clips for seed in a.seeds or [None]]


def wanted_targets(a: argparse.Namespace) -> set[int]:
    return set(learning_suite.point_targets(a.samples, a.points))


def curve_targets(a: argparse.Namespace, name: str) -> set[int]:
    """The evaluation points (sample targets) run ``name``'s committed curve holds."""
    f = REPO / a.out / f"{name}.curve.json"
    return {p["target"] for p in json.loads(f.read_text())} if f.exists() else set()


def run_folder(a: argparse.Namespace, name: str) -> Path:
    return Path(a.runs) / Path(a.out).name / name


def progress(entry: dict) -> tuple[int, int]:
    """(curve points present, points wanted) of one queued suite, from its committed curves."""
    a = suite_args(entry)
    targets = wanted_targets(a)
    have = sum(len(curve_targets(a, name) & targets) for name in run_names(a))
    return have, len(run_names(a)) * len(targets)


def complete(entry: dict) -> bool:
    have, want = progress(entry)
    return have >= want


def trained(entry: dict) -> list[tuple[str, int]]:
    """(run, samples in its checkpoint) of each of a suite's run folders that exists on this machine."""
    a = suite_args(entry)
    return [(name, learning_suite.samples_of(run_folder(a, name))) for name in run_names(a)
            if (run_folder(a, name) / "checkpoint.pt").exists()]


# Wall time per trained sample, evaluations and start-ups included, until a runner has measured its own: the dog's
# 1M pieces took 714–1,111 s of training at 900–1,400 samples/s, and each point adds an evaluation of 32 episodes of
# 20 s (52–55 s, two at once) and a trainer start (6 s), so 1.05–1.08 (2026-12-24); 1.15 leaves room for a slower
# evaluation (a policy that survives longer) and the untrained evaluation
FIT_MARGIN = 1.15


def samples_to_train(entry: dict) -> int:
    """Samples a suite still has to train on this machine: its budget for each run whose curve is short of its
    points, less what that run's folder already holds."""
    a = suite_args(entry)
    targets = wanted_targets(a)
    return sum(max(0, a.samples - learning_suite.samples_of(run_folder(a, name))) for name in run_names(a)
               if not targets <= curve_targets(a, name))


def parse_deadline(text: str, now: dt.datetime | None = None) -> dt.datetime:
    """``HH:MM`` (today, local time) or an ISO date and time; one that has passed is refused."""
    now = now or dt.datetime.now()
    try:
        when = (dt.datetime.combine(now.date(), dt.time.fromisoformat(text)) if len(text) <= 8
                else dt.datetime.fromisoformat(text))
    except ValueError:
        raise QueueError(f"--deadline {text!r}: give HH:MM (today) or an ISO date and time") from None
    if when <= now:
        raise QueueError(f"--deadline {text}: that time has passed ({now:%F %H:%M} now)")
    return when


def fits(entry: dict, deadline: dt.datetime | None, rate: float | None, margin: float = FIT_MARGIN,
         now: dt.datetime | None = None) -> tuple[bool, str]:
    """Whether a suite is expected to finish by ``deadline`` at ``rate`` samples/s (× ``margin`` for what is not
    training), and the reckoning in words."""
    if "rate" in entry:  # (the entry's own expected rate, where it is known to differ from its kind's)
        rate, margin = float(entry["rate"]), FIT_MARGIN
    if deadline is None or not rate:
        return True, ""
    need = samples_to_train(entry) / rate * margin
    left = (deadline - (now or dt.datetime.now())).total_seconds()
    return need <= left, f"needs ~{need / 60:.0f} min at {rate:.0f} samples/s, {max(left, 0) / 60:.0f} min left"


def freeze() -> Path:
    """This commit's tree, archived once into the state folder (the runs never see later edits)."""
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True,
                            check=True).stdout.strip()
    code = state_root() / "code" / commit
    if not (code / "COMMIT").exists():
        code.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "archive", "HEAD"], cwd=REPO, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(code)], input=archive, check=True)
        (code / "COMMIT").write_text(commit + "\n")
    return code


def claim_files(entry: dict) -> list[Path]:
    """Where the runner working on ``entry`` says so: one file per run of the suite (its --out folder's name and
    the run's), so two suites that share a run never train at once and two that share only an --out (seeds split
    between cores) do."""
    a = suite_args(entry)
    return [learning_suite.runs_root() / "claims" / f"{Path(a.out).name}--{run}.json" for run in run_names(a)]


def claimed_elsewhere(entry: dict, me: int) -> int | None:
    """The pid of another live runner working on one of ``entry``'s runs (a queue may list a run under both
    cores, or be edited so that one moves while the other core still runs it), else None."""
    return run_claims.claimed_elsewhere(claim_files(entry), me)


def kind(entry: dict) -> str:
    """What a suite's rate is measured for: ``dog`` (a dog clip's suite) or ``humanoid``. The dog's sample costs
    more (2026-12-24, one runner: BCE walk 2,142 samples/s over its suite, the dog's pace 1,156–1,443)."""
    return "dog" if set(suite_args(entry).clips) & set(learning_suite.DOG_CLIPS) else "humanoid"


def next_suite(pending: list[dict], deadline: dt.datetime | None, rate: float | None, margin: float,
               said: set, measured: dict[str, float] | None = None) -> dict | None:
    """The first pending suite expected to finish by the deadline; each one left for later is said once. A suite
    is reckoned at the rate ``measured`` holds for its :func:`kind` (no margin: measured over whole suites), else at
    ``rate`` × ``margin``."""
    measured = measured or {}
    for e in pending:
        k = kind(e)
        ok, why = fits(e, deadline, *((measured[k], 1.0) if k in measured else (rate, margin)))
        if ok:
            return e
        if e["name"] not in said:
            said.add(e["name"])
            print(f"[{time.strftime('%F %T')}] {e['name']}: left for later ({why}, deadline {deadline:%H:%M})",
                  flush=True)
    return None


def run_core(core: str, queue_file: Path, code: Path, deadline: dt.datetime | None = None,
             rate: float | None = None) -> int:
    """Work down one core's queue (the runner process): each time, the first suite whose curves are short of
    their points and that fits before ``deadline``, the queue file read again (so it may be edited while it
    runs). SIGTERM reaches the suite and its trainer (one process group): the trainer finishes its iteration and
    checkpoints. SIGUSR1 (``stop --drain``) lets the suite under way finish and starts no other."""
    stopping, draining, tried, said, queue, measured = [], [], set(), set(), None, {}
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(True))
    signal.signal(signal.SIGUSR1, lambda *_: draining.append(True))
    while not stopping and not draining:
        queue = reread_queue(queue_file, queue)
        pending = [e for e in queue.get(core, []) if e["name"] not in tried and not complete(e)
                   and claimed_elsewhere(e, os.getpid()) is None]
        e = next_suite(pending, deadline, rate, FIT_MARGIN, said, measured)
        if e is None:
            break
        tried.add(e["name"])  # (a suite that stops short, e.g. on an error, is not started again by this runner)
        before, t0 = samples_to_train(e), time.monotonic()
        claims = run_claims.claim(claim_files(e), core)
        have, want = progress(e)
        args = [x if not x.startswith("bench/results") else str(REPO / x) for x in e["args"]]
        group = [str(c) for c in cores_of(core)]
        cmd = [sys.executable, "bench/learning_suite.py", *args, "--jobs", "1", "--cores", *group,
               *(["--threads", str(len(group))] if len(group) > 1 else [])]
        print(f"[{time.strftime('%F %T')}] {e['name']}: {have}/{want} points; {' '.join(cmd)}", flush=True)
        proc = subprocess.Popen(cmd, cwd=code, env={**os.environ, "PYTHONPATH": str(code)}, start_new_session=True)
        while proc.poll() is None:
            if stopping:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait()
                break
            time.sleep(2)
        run_claims.release(claims)
        gained = before - samples_to_train(e)
        if gained > 0 and not stopping:  # (measured over the whole suite, its evaluations included: no margin)
            measured[kind(e)] = gained / (time.monotonic() - t0)
        print(f"[{time.strftime('%F %T')}] {e['name']}: exit {proc.returncode}, {progress(e)[0]}/{want} points"
              + (f"; {measured[kind(e)]:.0f} samples/s ({kind(e)})" if kind(e) in measured else ""), flush=True)
    end = "stopped" if stopping else "drained: no suite started after the one under way" if draining else "queue done"
    print(f"[{time.strftime('%F %T')}] core {core}: {end}", flush=True)
    return 0


def live_runners(pids: Path) -> dict[str, int]:
    """The queue runners the pids file names that are still running (a pid since reused by another program does
    not count: its command line must be this script's runner)."""
    out = {}
    for core, pid in (json.loads(pids.read_text()) if pids.exists() else {}).items():
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"_run" in cmdline and any(x.endswith(b"long_runs.py") for x in cmdline):
            out[core] = pid
    return out


def free_to_start(key: str, queue: dict[str, list[dict]], live: dict[str, int], queue_file: str) -> None:
    """Refuse (QueueError) a runner for ``key`` that the queue lacks, or one whose cores a live runner holds."""
    if key not in queue:
        raise QueueError(f"--core {key}: {queue_file} has no queue for it (it has {', '.join(sorted(queue))})")
    busy = {c: p for c, p in live.items() if set(cores_of(c)) & set(cores_of(key))}
    if busy:
        raise QueueError(f"core {key}: queue runner {', '.join(f'{p} (core {c})' for c, p in busy.items())} "
                         "is on it; stop it first (stop --drain lets its suite finish)")


def start_runners(keys: list[str], queue_file: str, extra: list[str]) -> dict[str, int]:
    """One background runner per queue key, on this commit's frozen code; ``{key: pid}``."""
    code = freeze()
    learning_suite.runs_root().mkdir(parents=True, exist_ok=True)
    started = {}
    for core in keys:
        log = open(learning_suite.runs_root() / f"long-runs-core{core}.log", "a")
        p = subprocess.Popen([sys.executable, __file__, "_run", "--core", core, "--code", str(code),
                              "--queue", queue_file, *extra], stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True)
        started[core] = p.pid
        print(f"core {core}: queue runner {p.pid}, code {code}, log {log.name}")
    return started


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("command", choices=["status", "start", "stop", "_run"])
    ap.add_argument("--core", help="start or stop only this core's queue, or a group's (0,1: the runs that take "
                    "both cores); stop: every runner on one of these cores")
    ap.add_argument("--code", help="(internal) the frozen code folder")
    ap.add_argument("--queue", default=str(QUEUE))
    ap.add_argument("--deadline", help="start only suites expected to finish by then (HH:MM today, or ISO)")
    ap.add_argument("--drain", action="store_true", help="stop: let each runner finish the suite under way, then "
                    "start no other (a free core for a benchmark or CI without cutting a run short)")
    ap.add_argument("--rate", type=float, help="samples/s per core for --deadline's reckoning of a kind of suite "
                    "(dog, humanoid) its runner has not measured yet (without it nothing is skipped until measured)")
    a = ap.parse_args()
    try:
        queue = load_queue(Path(a.queue))
        key = ",".join(map(str, cores_of(a.core))) if a.core is not None else None
        deadline = parse_deadline(a.deadline) if a.deadline else None
        if a.rate is not None and a.rate <= 0:
            raise QueueError(f"--rate must be positive, got {a.rate}")
    except QueueError as err:
        raise SystemExit(f"error: {err}") from None
    pids = learning_suite.runs_root() / "long_runs.pids.json"
    if a.command == "status":
        for core, entries in sorted(queue.items()):
            for e in entries:
                have, want = progress(e)
                print(f"core {core}  {e['name']:<32} {have}/{want} points  {suite_args(e).out}"
                      + "".join(f"\n          {run}: {n:,} samples trained" for run, n in trained(e)))
        return 0
    if a.command == "_run":
        return run_core(key, Path(a.queue), Path(a.code), deadline, a.rate)
    live = live_runners(pids)
    if a.command == "stop":
        for core, pid in live.items():
            if key is None or set(cores_of(core)) & set(cores_of(key)):
                os.kill(pid, signal.SIGUSR1 if a.drain else signal.SIGTERM)
                print(f"{'draining' if a.drain else 'stopping'} queue runner {pid} (core {core})")
        return 0
    keys = [key] if key is not None else sorted(k for k in queue if len(cores_of(k)) == 1)
    try:
        for k in keys:
            free_to_start(k, queue, live, a.queue)
    except QueueError as err:
        raise SystemExit(f"error: {err}") from None
    extra = [*(["--deadline", deadline.isoformat()] if deadline else []), *(["--rate", str(a.rate)] if a.rate else [])]
    pids.write_text(json.dumps({**live, **start_runners(keys, a.queue, extra)}))
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
