"""The distributed service end to end: real processes, real gRPC on loopback, real Redis."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

from amprl.nn.precision import resolve_precision

from tests.conftest import REPO
from tests.integration.cluster_procs import TINY, Procs, interrupt, sigint_ignored

SETS = [a for s in TINY for a in ("--set", s)]
ANY_PORT = ["--set", "cluster.replay_port=0", "--set", "cluster.learner_port=0", "--set", "cluster.discriminator_port=0"]


def amprl(*args, check=True, timeout=300):
    r = subprocess.run([sys.executable, "-m", "amprl.cli.main", *map(str, args)], cwd=REPO, capture_output=True,
                       text=True, timeout=timeout)
    if check and r.returncode != 0:
        raise AssertionError(f"amprl {' '.join(map(str, args))} exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
    return r


def rows(path):
    return [json.loads(x) for x in (path / "metrics.jsonl").read_text().splitlines()]


def test_cluster_up_with_two_actors_trains_reports_status_stops_on_ctrl_c_and_its_run_evaluates(tmp_path):
    run = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "amprl.cli.main", "cluster", "up", "--actors", "2", "--max-samples",
                          "10000000", "--out", str(run), *SETS, *ANY_PORT], cwd=REPO, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, preexec_fn=sigint_ignored)  # Ctrl-C must still work
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and not ((run / "metrics.jsonl").exists() and len(rows(run)) >= 3):
            assert p.poll() is None, p.communicate()
            time.sleep(0.2)
        st = json.loads(amprl("cluster", "status", "--run", run, "--json").stdout)
        text = amprl("cluster", "status", "--run", run).stdout
    finally:
        out, err = interrupt(p)  # Ctrl-C: the learner finishes its iteration and checkpoints
    assert {r: e["health"] for r, e in st["roles"].items()} == {
        "learner": "SERVING", "replay": "SERVING", "discriminator": "SERVING"}, st
    assert len(st["actors"]) == 2 and all(a["num_envs"] == 4 for a in st["actors"].values())
    assert st["policy_version"][1] >= 2 and st["disc_version"][1] >= 1
    assert st["roles"]["replay"]["info"]["double_consumed_total"] == 0
    assert "live actors    2" in text and "SERVING" in text
    assert p.returncode == 0, err
    assert "cluster up: run" in out and "cluster stopped (learner exit code 0)" in out
    r = rows(run)
    assert [m["iteration"] for m in r] == list(range(1, len(r) + 1)) and len(r) >= 3
    # every row: trained at learner version (0, iteration - 1) on data of that very version (lag 0, the default)
    assert [m["policy_version"] for m in r] == [[0, m["iteration"] - 1] for m in r]
    assert all(m["policy_lag_max"] == 0 and m["policy_lag_counts"] == [(m["samples"] - p["samples"]) // 32]  # segments
               for p, m in zip([{"samples": 0}, *r], r))
    ckpt = torch.load(run / "checkpoint.pt", weights_only=True)["counters"]
    assert ckpt["samples"] == r[-1]["samples"] and ckpt["iteration"] == len(r)  # nothing lost on Ctrl-C
    res = json.loads(amprl("eval", run, "--json", "--episodes", "2").stdout)
    # 2 episodes of the cluster's policy: one that did not fall ran to the limit (the style task ends no other way)
    assert res["episode_steps"] == 300 and (res["fall_rate"] == 0) == (res["episode_length"] == 300)
    assert res["fall_rate"] in (0.0, 0.5, 1.0) and 0 < res["pose_error_m"] < 1
    assert (run / "discriminator.pt").exists()
    r = amprl("train", "--resume", run, check=False)  # the embedded trainer knows whose run it is
    assert r.returncode == 2 and "trained by the cluster" in r.stderr


@pytest.mark.parametrize("recipe", [[], ["--config", "deepmimic"]], ids=["defaults", "deepmimic"])
def test_one_actor_with_lag_zero_matches_the_embedded_trainer(tmp_path, recipe):
    """Same seed, 1 actor, max_policy_lag 0. The first iteration is the same computation in both
    drivers (same initial networks, env seed, action noise stream, D, minibatch order), so its
    numbers match to float precision. From the second on, D differs: its policy samples come from
    the replay's own RNG stream instead of the embedded trainer's one shared stream, so later
    iterations agree only within a tolerance (the episodes still match while the policies are
    this close). Both run the episode-length curriculum: actors take the limit from their policy
    version, the embedded trainer from its samples, and the two agree. The same holds under the
    authors' recipe (its D balance, D steps derived per batch, style reward x 2, the root in world
    axes, the pow-4 time-limit schedule), the candidate for the defaults."""
    emb, clu = tmp_path / "embedded", tmp_path / "cluster"
    sets = [*recipe, *SETS, "--set", "cluster.max_policy_lag=0", "--set", "env.episode_steps_start=5",
            "--set", "env.episode_anneal_samples=1024"]
    e = subprocess.Popen([sys.executable, "-m", "amprl.cli.main", "train", "--out", str(emb), "--max-samples", "1024", *sets],
                         cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    amprl("cluster", "up", "--actors", "1", "--max-samples", "1024", "--out", clu, *sets, *ANY_PORT)
    assert e.wait(timeout=300) == 0, e.stderr.read()
    a, b = rows(emb), rows(clu)
    assert len(a) == len(b) == 4
    for k in ("style_reward", "task_reward", "episode_length", "episodes_ended", "policy_loss", "value_loss",
              "approx_kl", "clip_fraction"):
        assert b[0][k] == pytest.approx(a[0][k], rel=1e-5, abs=1e-7), k
    assert [m["episodes_ended"] for m in b[:2]] == [m["episodes_ended"] for m in a[:2]]
    for x, y in zip(a[1:], b[1:]):
        assert y["style_reward"] == pytest.approx(x["style_reward"], abs=0.02)
        assert y["episode_length"] == pytest.approx(x["episode_length"], rel=0.25)
        assert y["policy_lag_mean"] == 0.0
        assert y["disc_sample_ahead_transitions"] == 0  # 1 actor at lag 0: D never samples ahead (the embedded order)
    assert [m["policy_version"] for m in b] == [[0, i] for i in range(4)]
    limits = [m["time_limit"] for m in a]
    assert [m["time_limit"] for m in b] == limits and limits[0] == 5 and limits == sorted(set(limits))
    # train.precision reaches every role: the learner, the discriminator and the actor run what the embedded
    # trainer ran (the first rows above match to 1e-5 only if the actor's rollout had the same precision)
    want = f"precision {resolve_precision('auto')}"
    for log in ("learner", "discriminator", "actor-0"):
        assert want in (clu / "logs" / f"{log}.log").read_text(), log
    # D's step in both: the config's, in every embedded row and every cluster row that reports a D round
    base = yaml.safe_load((emb / "config.yaml").read_text())["amp"]["learning_rate"]
    assert [m["disc_learning_rate"] for m in a] == [base] * 4
    assert [m["disc_learning_rate"] for m in b if "disc_learning_rate" in m] == [base] * sum("disc_learning_rate" in m for m in b)
    assert sum("disc_learning_rate" in m for m in b) >= 3  # (none in the first row: no D round had been published)


def test_killed_actors_replay_learner_and_discriminator_recover_without_double_consumption(tmp_path):
    c = Procs(tmp_path, sets=["train.checkpoint_every=2", "cluster.checkpoint_every_rounds=2"])
    try:
        c.servers()
        c.actor("actor-0")
        c.actor("actor-1")
        c.wait_rows(2)

        # 1. SIGKILL an actor mid-stream: training continues on the other; a new one joins
        c.kill("actor-0")
        n = len(c.rows())
        c.wait_rows(n + 2)
        c.actor("actor-2")
        info = c.replay_info()
        assert info.double_consumed_total == 0

        # 2. SIGKILL + restart the replay: actors reconnect and resend; what it held is reported lost
        before = c.replay_info()
        c.kill("replay")
        counters = {k.decode(): int(v) for k, v in c.store.r.hgetall(c.store.key("replay", "counters")).items()}
        held = (counters.get("inserted_transitions_total", 0) - counters.get("consumed_transitions_total", 0)
                - counters.get("stale_dropped_transitions_total", 0))
        assert before.incarnation == 0
        c.replay_server()
        c.wait_healthy("replay")
        n = len(c.rows())
        c.wait_rows(n + 2)
        info = c.replay_info()
        assert info.incarnation == 1 and info.lost_transitions_total == held
        assert info.double_consumed_total == 0
        assert "reconnecting" in c.log("actor-1")

        # 3. SIGKILL + restart the learner right after an odd iteration (its checkpoint is one behind)
        deadline = time.monotonic() + 120
        while len(c.rows()) % 2 == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        c.kill("learner")
        ckpt = torch.load(c.run_dir / "checkpoint.pt", weights_only=True)["counters"]
        head_before = c.store.latest("policy")
        assert head_before["updates"] > ckpt["updates"]  # it had published versions it never checkpointed
        c.learner(resume=True)
        c.wait_healthy("learner")
        c.wait_rows(ckpt["iteration"] + 3)
        head = c.store.latest("policy")
        assert head["incarnation"] == 1 and head["updates"] > ckpt["updates"]
        r = c.rows()
        assert [m["iteration"] for m in r] == list(range(1, len(r) + 1))  # the lost iteration is superseded
        assert c.replay_info().stale_dropped_segments_total > 0  # from the lost policy versions

        # 4. SIGKILL + restart the discriminator: resumes from discriminator.pt, incarnation + 1
        d_before = c.store.latest("disc")
        c.kill("discriminator")
        c.discriminator()
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and (c.store.latest("disc") or {}).get("incarnation", 0) < 1:
            time.sleep(0.1)
        d_after = c.store.latest("disc")
        assert d_after["incarnation"] == d_before["incarnation"] + 1
        # from its last checkpoint (every 2 rounds; a kill may land between a publish and its checkpoint)
        assert d_after["updates"] >= d_before["updates"] - 2
        assert (d_after["incarnation"], d_after["updates"]) > (d_before["incarnation"], d_before["updates"])
        n = len(c.rows())
        c.wait_rows(n + 2)
        info = c.replay_info()
        assert info.double_consumed_total == 0
        assert info.inserted_segments_total >= info.consumed_segments_total + info.queue_segments
    finally:
        c.close()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_sigkill_of_cluster_up_takes_every_role_down_and_the_learner_checkpoints(tmp_path):
    """Roles run in their own sessions (a terminal's Ctrl-C reaches only the launcher), so without
    care they would outlive a SIGKILLed launcher; they get SIGTERM when it dies and stop cleanly."""
    from cluster.store import Store

    run = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "amprl.cli.main", "cluster", "up", "--actors", "1", "--max-samples",
                          "100000000", "--out", str(run), *SETS, *ANY_PORT], cwd=REPO, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        while not ((run / "metrics.jsonl").exists() and len(rows(run)) >= 2):
            assert p.poll() is None and time.monotonic() < deadline, p.communicate()
            time.sleep(0.2)
        info = json.loads((run / "cluster.json").read_text())
        store = Store(info["redis_url"], info["run_id"])  # (the launcher's own redis-server: no password)
        pids = [r["pid"] for r in store.roles().values()] + [a["pid"] for a in store.live_actors().values()]
        assert len(pids) == 4 and all(_alive(x) for x in pids)
    finally:
        p.kill()  # SIGKILL: no chance to stop anything itself
        p.communicate()
    deadline = time.monotonic() + 90
    while any(_alive(x) for x in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [x for x in pids if _alive(x)], "roles outlived their SIGKILLed launcher"
    assert (run / "checkpoint.pt").exists() and (run / "discriminator.pt").exists()  # SIGTERM: clean stops
    assert "learner stopped" in (run / "logs" / "learner.log").read_text()


def test_the_cluster_trains_a_converted_character(tmp_path):
    """The paper's dog through `cluster up`: actors, replay, learner and discriminator all build the character the
    run's config names (a converted MJCF), the learner's rows count its samples, and its run folder evaluates."""
    src = Path(os.environ.get("AMPRL_FIXTURES", REPO.parent / "shared" / "fixtures")) / "deepmimic_dog3d"
    amprl("characters", "convert", src / "characters" / "dog3d.txt", "--controller",
          src / "controllers" / "dog3d_rot_ctrl.txt", "-o", tmp_path / "dog3d.xml")
    run = tmp_path / "run"
    amprl("cluster", "up", "--actors", "1", "--max-samples", "512", "--out", run, *SETS, *ANY_PORT,
          "--set", f"character.name={tmp_path / 'dog3d.xml'}", "--motion", src / "motions" / "dog3d_trot.txt")
    r = rows(run)
    assert r and r[-1]["samples"] >= 512
    assert yaml.safe_load((run / "config.yaml").read_text())["character"]["name"] == str(tmp_path / "dog3d.xml")
    res = json.loads(amprl("eval", run, "--json", "--episodes", "2", "--steps", "10").stdout)
    assert res["episode_length"] > 0
