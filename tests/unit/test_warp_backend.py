"""env.backend=warp against the C backend, on Warp's CPU device (issue 20).

Cost: the first use of MuJoCo Warp on a machine compiles its kernels (about 2 minutes on a 2-core CI
box; cached in ~/.cache/warp afterwards); on Warp's CPU device one control step of 4 envs takes about
0.3 s. So the tests share one pair of envs; the parity test takes 300 control steps (about 80 s),
the others a few dozen.
"""

from __future__ import annotations

import numpy as np
import pytest

from amprl.builder import build_env
from amprl.config import Config

pytestmark = pytest.mark.usefixtures("needs_warp")

N = 4
SETS = [f"env.num_envs={N}", "env.warp_device=cpu"]


@pytest.fixture(scope="module")
def envs():
    c = build_env(Config.load(overrides=SETS), seed=3)
    w = build_env(Config.load(overrides=[*SETS, "env.backend=warp"]), seed=3)
    return c, w


def actions(env, rng, scale=0.1):
    from amprl.builder import mean_reference_action

    mean = mean_reference_action(env.motion_lib)
    return np.clip(mean + rng.normal(0.0, scale, (env.num_envs, env.action_dim)), -1, 1)


FALL_WINDOW = 20  # control steps before an episode ends in which a fall is under way


@pytest.mark.slow
def test_three_hundred_steps_give_the_same_episode_ends_and_the_same_observations_and_features_outside_falls(envs):
    """300 control steps (10 s, nine or ten episodes per env) of near-reference actions on the walk clip.
    Episode ends (terminated, truncated, lengths) agree at every step. Observations and Φ agree to float32
    tolerance at every step of most episodes, and in every episode except in the last FALL_WINDOW steps before it
    ends: a fall in progress
    amplifies float32-vs-float64 differences (measured 2026-12-18: up to 30 in a velocity slot, from 10–18
    steps before the end), and the next reset, drawn on the host, brings both backends back together."""
    c, w = envs
    oc, ic = c.reset(seed=11)
    ow, iw = w.reset(seed=11)
    np.testing.assert_array_equal(oc, ow)  # resets are computed on the host: identical
    np.testing.assert_array_equal(ic["amp_obs"], iw["amp_obs"])
    rng = np.random.default_rng(0)
    T = 300
    err = np.zeros((T, N))
    phi_err = np.zeros((T, N))
    ends = np.zeros((T, N), dtype=bool)
    for t in range(T):
        a = actions(c, rng)
        rc, rw = c.step(a), w.step(a)
        np.testing.assert_array_equal(rc[2], rw[2], err_msg=f"terminated differs at step {t}")
        np.testing.assert_array_equal(rc[3], rw[3], err_msg=f"truncated differs at step {t}")
        np.testing.assert_allclose(rw[1], rc[1], atol=1e-5)  # task reward (style: 0)
        if "episodes" in rc[4]:
            np.testing.assert_array_equal(rc[4]["episodes"]["length"], rw[4]["episodes"]["length"])
        # float32 physics against float64: observations (velocities up to ~10) agree to a few 1e-4
        err[t] = (np.abs(rw[0] - rc[0]) / (5e-3 + 1e-3 * np.abs(rc[0]))).max(axis=1)
        phi_err[t] = (np.abs(rw[4]["amp_obs"] - rc[4]["amp_obs"]) / (5e-3 + 1e-3 * np.abs(rc[4]["amp_obs"]))).max(axis=1)
        ends[t] = rc[2] | rc[3]
    assert ends.sum() >= 3 * N  # every env ended episodes: resets are part of what is compared
    # steps until each env's next episode end (T - t when none follows)
    to_end = np.full((T, N), T)
    nxt = np.full(N, T)
    for t in range(T - 1, -1, -1):
        nxt = np.where(ends[t], t, nxt)
        to_end[t] = nxt - t
    calm = to_end >= FALL_WINDOW
    # and most episodes agree at every one of their steps, the fall included (measured: 3 of 35 did not)
    episode = np.cumsum(np.vstack([np.zeros((1, N), dtype=bool), ends[:-1]]), axis=0) * N + np.arange(N)
    ended = np.isin(episode, episode[ends])
    off = np.unique(episode[ended & ((err > 1) | (phi_err > 1))])
    assert len(off) <= 0.25 * ends.sum(), f"{len(off)} of {ends.sum()} episodes leave float32 tolerance"
    worst = np.unravel_index(np.argmax(np.where(calm, err, 0)), err.shape)
    assert err[calm].max() <= 1, f"obs differ by more than 5e-3 + 1e-3·|x| at step {worst[0]} of env {worst[1]}"
    assert phi_err[calm].max() <= 1, "Φ differ by more than 5e-3 + 1e-3·|x| outside a fall"
    assert 0 < err.max()  # (two different simulators: not a copy of one backend)


def test_contact_falls_and_resets_match(envs):
    """Zero PD targets make the character fold and hit the floor: early termination at the same step,
    and the same reset states after it (the host draws them from one RNG stream)."""
    c, w = envs
    c.reset(seed=5)
    w.reset(seed=5)
    ends_c, ends_w = [], []
    a = np.zeros((N, c.action_dim))
    for _ in range(45):
        rc, rw = c.step(a), w.step(a)
        ends_c.append(rc[2].copy())
        ends_w.append(rw[2].copy())
        np.testing.assert_allclose(rw[0], rc[0], atol=5e-2, rtol=1e-2)
    assert np.array_equal(ends_c, ends_w) and np.any(ends_c)


def test_checkpoint_state_round_trips_through_the_device(envs, tmp_path):
    c, w = envs
    w.reset(seed=2)
    rng = np.random.default_rng(1)
    for _ in range(3):
        w.step(actions(w, rng))
    s = w.state_dict()
    a = actions(w, rng)
    before = w.step(a)[0]
    w.load_state_dict(s)
    np.testing.assert_allclose(w.step(a)[0], before, atol=1e-6)
    c.load_state_dict(s)  # the same state format: a warp checkpoint continues on the C backend
    np.testing.assert_allclose(c.step(a)[0], before, atol=5e-3, rtol=1e-3)


def test_amprl_train_runs_checkpoints_and_resumes_on_the_warp_backend(tmp_path):
    """The `amprl train` command itself, in this process (CliRunner) so that it finds Warp's kernels
    already loaded: a first run, then --resume to a larger budget."""
    import json

    from typer.testing import CliRunner

    from amprl.cli.main import app

    run = tmp_path / "run"
    tiny = ["env.backend=warp", f"env.num_envs={N}", "train.steps_per_iteration=8", "ppo.hidden=[32]", "amp.hidden=[32]",
            "amp.batch_size=16", "amp.updates_per_iteration=1", "amp.replay_size=1000"]
    sets = [x for s in tiny for x in ("--set", s)]
    runner = CliRunner()
    for args in (["train", "--out", str(run), "--max-samples", "64", *sets],
                 ["train", "--resume", str(run), "--max-samples", "96"]):
        r = runner.invoke(app, args)
        assert r.exit_code == 0, (r.output, r.exception)
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["samples"] for r in rows] == [32, 64, 96]
    assert all(np.isfinite(r["policy_loss"]) and np.isfinite(r["style_reward"]) for r in rows)
    assert "backend: warp" in (run / "config.yaml").read_text()
    # eval and render run a trained policy on C MuJoCo, so a run trained on a GPU evaluates on a machine
    # without one: here its config says the worlds were on cuda
    from amprl.builder import load_trained_run
    from amprl.env.env import CharacterEnv
    from amprl.eval import evaluate

    cfg_file = run / "config.yaml"
    cfg_file.write_text(cfg_file.read_text().replace("warp_device: cpu", "warp_device: cuda"))
    assert "warp_device: cuda" in cfg_file.read_text()
    assert type(load_trained_run(run).env) is CharacterEnv
    assert evaluate(run, episodes=2, max_steps=10)["episode_length"] > 0


def test_a_converted_character_runs_on_the_warp_backend_as_on_the_c_one(tmp_path):
    """The paper's dog (amprl characters convert) on env.backend=warp: identical resets, then 20 control steps of
    near-reference actions with the same episode ends and observations and Φ within 5e-3 (measured: ≤ 2e-3)."""
    import amprl.character.deepmimic_mjcf as dm
    from amprl.character.deepmimic_file import load_character_file
    from tests.conftest import FIXTURES

    src = FIXTURES / "deepmimic_dog3d"
    xml, _ = dm.write_character(load_character_file(src / "characters" / "dog3d.txt",
                                                    src / "controllers" / "dog3d_rot_ctrl.txt"), tmp_path / "dog3d.xml")
    sets = [*SETS, f"character.name={xml}", f'motion.clips=["{src / "motions" / "dog3d_trot.txt"}"]']
    c = build_env(Config.load(overrides=sets), seed=3)
    w = build_env(Config.load(overrides=[*sets, "env.backend=warp"]), seed=3)
    assert w.character.spec.name == "dog3d" and w.action_dim == c.action_dim
    oc, _ = c.reset(seed=1)
    ow, _ = w.reset(seed=1)
    np.testing.assert_array_equal(oc, ow)
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = actions(c, rng)
        rc, rw = c.step(a), w.step(a)
        np.testing.assert_allclose(rw[0], rc[0], atol=5e-3)
        np.testing.assert_allclose(rw[4]["amp_obs"], rc[4]["amp_obs"], atol=5e-3)
        assert rc[2].tolist() == rw[2].tolist() and rc[3].tolist() == rw[3].tolist()
