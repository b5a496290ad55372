"""`amprl train / eval / render / plot / export` as real subprocesses on a small config."""

import json
import signal
import subprocess
import sys
import time

import imageio.v2 as imageio
import imageio_ffmpeg
import pytest
import torch

from amprl.config import Config
from tests.integration.test_motions_cli import amprl
from tests.conftest import REPO

SMALL = ["--set", "env.num_envs=8", "--set", "train.steps_per_iteration=32", "--set", "ppo.hidden=[64,64]",
         "--set", "amp.hidden=[64,64]", "--set", "amp.replay_size=5000", "--set", "train.checkpoint_every=2"]
EVAL_KEYS = {"episode_length", "fall_rate", "task_return", "style_reward", "pose_error_m", "pose_error_horizon_m",
             "pose_error_heading_free_m",
             "horizon_steps", "episode_steps", "nearest_pose_m", "still_task_return"}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs") / "walk"
    r = amprl("train", "--out", d, "--max-samples", "1024", *SMALL)
    assert f"run folder: {d}" in r.stdout and "checkpoint" in r.stdout
    return d


def test_a_short_run_writes_every_artefact(run):
    assert (run / "checkpoint.pt").stat().st_size > 0
    assert "num_envs: 8" in (run / "config.yaml").read_text()
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["samples"] for r in rows] == [256, 512, 768, 1024]
    for key in ("style_reward", "task_reward", "episode_length", "disc_ref_accuracy", "disc_policy_accuracy",
                "disc_grad_penalty", "disc_loss", "policy_loss", "value_loss", "samples_per_second", "policy_version"):
        assert key in rows[-1]
    # the policy that collected the 4th rollout: 3 updates less its lag (1 when collection overlapped the update)
    assert [r["policy_lag"] for r in rows] == [0] + [1 if r["overlap"] else 0 for r in rows[:-1]]
    assert rows[-1]["policy_version"] == [0, 3 - rows[-1]["policy_lag"]]
    assert list((run / "tb").glob("events.out.tfevents.*"))
    state = torch.load(run / "checkpoint.pt", weights_only=True)  # loads without running code
    assert {"policy", "value", "disc", "policy_opt", "value_opt", "disc_opt", "replay", "rng", "torch_rng", "env",
            "counters"} <= set(state)


def test_eval_json(run):
    res = json.loads(amprl("eval", run, "--json", "--episodes", "3").stdout)
    assert set(res) == EVAL_KEYS
    # 3 episodes: the fall rate is a count of 3, and (style task: no other termination) an episode that
    # did not fall ran to the 300-step limit
    assert res["fall_rate"] * 3 == pytest.approx(round(res["fall_rate"] * 3))
    assert (res["fall_rate"] == 0) == (res["episode_length"] == 300)
    assert res["task_return"] == 0.0 and res["still_task_return"] == 0.0  # style task
    assert 0 <= res["style_reward"] <= Config().amp.style_reward_scale and 0 < res["pose_error_m"] < 1 and 0 < res["pose_error_horizon_m"] < 1
    assert res["horizon_steps"] == 60
    assert 0 < res["nearest_pose_m"] < res["pose_error_horizon_m"]  # the nearest frame of any clip, not the timed one


def test_render_plot_export(run, tmp_path):
    amprl("render", run, "-o", tmp_path / "v.mp4", "--steps", "20", "--width", "160", "--height", "120",
          "--still", tmp_path / "s.png", "--still-step", "20")
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "v.mp4"))
    assert next(reader)["size"] == (160, 120) and sum(1 for _ in reader) == 21
    assert imageio.imread(tmp_path / "s.png").shape == (120, 160, 3)
    amprl("plot", run, "-o", tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 10_000
    r = amprl("export", run, "--onnx", tmp_path / "p.onnx")
    assert "max error" in r.stdout
    from amprl.export import check_onnx

    assert check_onnx(run, tmp_path / "p.onnx", num=256, seed=3) < 1e-4


def _weights(path):
    s = torch.load(path / "checkpoint.pt", weights_only=True)
    return s, {f"{m}.{k}": v for m in ("policy", "value", "disc") for k, v in s[m].items()}


def test_resume_continues_exactly(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    amprl("train", "--out", a, "--max-samples", "2048", *SMALL)
    amprl("train", "--resume", a, "--max-samples", "4096")
    amprl("train", "--out", b, "--max-samples", "4096", *SMALL)
    sa, wa = _weights(a)
    sb, wb = _weights(b)
    assert sa["counters"]["samples"] == sb["counters"]["samples"] == 4096
    assert sa["counters"]["incarnation"] == 1 and sb["counters"]["incarnation"] == 0
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k
    for opt, moment in (("policy_opt", "exp_avg"), ("disc_opt", "momentum_buffer")):  # Adam; D: SGD with momentum
        assert torch.equal(sa[opt]["state"][0][moment], sb[opt]["state"][0][moment])


@pytest.mark.parametrize("sig, how", [(signal.SIGINT, "Ctrl-C"), (signal.SIGTERM, "SIGTERM")])
def test_ctrl_c_or_sigterm_stops_cleanly_and_keeps_the_work(tmp_path, sig, how):
    """SIGTERM is how kill, docker stop and Kubernetes end a process: it keeps the work like Ctrl-C."""
    d = tmp_path / "long"
    p = subprocess.Popen([sys.executable, "-m", "amprl.cli.main", "train", "--out", str(d), "--max-samples", "10000000", *SMALL],
                         cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline:
        if (d / "metrics.jsonl").exists() and len((d / "metrics.jsonl").read_text().splitlines()) >= 2:
            break
        time.sleep(0.2)
    p.send_signal(sig)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert f"stopped ({how})" in out and f"amprl train --resume {d}" in out
    rows = (d / "metrics.jsonl").read_text().splitlines()
    state = torch.load(d / "checkpoint.pt", weights_only=True)
    assert state["counters"]["samples"] == 256 * len(rows)  # every finished iteration is in the checkpoint


def test_bad_run_arguments_are_clear(tmp_path, run):
    r = amprl("train", "--resume", tmp_path, check=False)
    assert r.returncode == 2 and "not a run folder" in r.stderr
    r = amprl("train", "--out", run, "--max-samples", "10", check=False)
    assert r.returncode == 2 and "already holds a run" in r.stderr
    r = amprl("train", "--set", "ppo.gamma=2", "--out", tmp_path / "x", check=False)
    assert r.returncode == 2 and "ppo.gamma" in r.stderr
    r = amprl("train", "--task", "juggle", "--out", tmp_path / "y", check=False)
    assert r.returncode == 2 and "task.name" in r.stderr
    r = amprl("eval", tmp_path, check=False)
    assert r.returncode == 2 and "not a run folder" in r.stderr


@pytest.mark.parametrize("cmd", ["train", "eval", "render", "plot", "export"])
def test_run_commands_have_help(cmd):
    r = amprl(cmd, "--help")
    assert "Usage" in r.stdout
