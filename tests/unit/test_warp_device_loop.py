"""env.warp_loop=device (issue 20): the env's whole control step on the Warp device, on Warp's CPU device.

Each step's observation, Φ, reward and termination are held to the host env's numpy functions on the
same simulator state (copied off the device just before the resets); resets take the reference-state
pool's rows in order; a trainer on the device loop resumes exactly. Cost: about 60 control steps of 4
envs (0.3 s each on Warp's CPU device) and 8 small training iterations.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from amprl.builder import build_env, mean_reference_action
from amprl.config import Config
from amprl.env.device_check import HostCheck, worst
from amprl.env.device_loop import DeviceLoop, make_device_loop
from amprl.errors import ConfigError

pytestmark = pytest.mark.usefixtures("needs_warp")


N = 4
SETS = ["env.backend=warp", "env.warp_device=cpu", f"env.num_envs={N}"]


def test_each_device_step_equals_the_host_functions_on_the_same_state():
    cfg = Config.load(overrides=[*SETS, "task.name=heading", "env.episode_steps=24", "task.resample_steps_min=7",
                                 "task.resample_steps_max=12"])
    env = build_env(cfg, seed=4)
    env.reset(seed=4)
    loop = DeviceLoop(env, seed=1, steps_per_rollout=8)
    check = HostCheck(loop)  # scores each step's pre-reset state, copied off the device, with the host's functions
    rng = np.random.default_rng(0)
    mean = mean_reference_action(env.motion_lib)
    ends = resets = 0
    acc = np.zeros(N)
    errors = []
    for step in range(60):
        a = np.clip(mean + rng.normal(0, 0.05, (N, env.action_dim)), -1, 1)
        a[:2] = 0.0  # zero PD targets fold the character: envs 0 and 1 fall, 2 and 3 reach the time limit
        rows = int(loop.pool_next)
        (obs, next_obs, reward, term, trunc, amp_obs, length, ret), err = check.step(torch.as_tensor(a, dtype=torch.float32))
        errors.append(err)
        done = (term | trunc).numpy()
        ends += int(term.sum())
        # the reset envs took the pool's next rows, in env order
        np.testing.assert_allclose(loop.qpos[done].numpy(), loop.pool[0][rows : rows + done.sum()].numpy(), atol=1e-6)
        assert np.all(loop.episode_step[done].numpy() == 0)
        acc += reward.numpy()
        np.testing.assert_allclose(ret.numpy(), acc, rtol=1e-5)  # each episode's task return so far
        acc[done] = 0.0
        resets += int(done.sum())
    assert ends >= 2 and resets > ends, (ends, resets)  # falls and time limits both reset envs
    w = worst(errors)  # observations, Φ, reward within float32 tolerance; terminations, truncations, resets exact
    assert all(w[k] <= 1.0 for k in ("obs", "phi", "reward", "reset_obs")) and w["obs"] > 0, w
    assert w["terminated_mismatch"] == w["truncated_mismatch"] == w["reset_rows_mismatch"] == 0, w
    loop.finish()
    old = loop.pool[0].clone()  # half the pool used: the next rollout starts with a new one, drawn on the device
    loop.pool_next.fill_(loop.pool_size // 2)
    loop.prepare()
    assert int(loop.pool_next) == 0 and not torch.equal(loop.pool[0], old)


def test_a_trainer_on_the_device_loop_resumes_exactly(tmp_path):
    from amprl.train import Trainer

    tiny = [*SETS, "task.name=heading", "env.warp_loop=device", "train.steps_per_iteration=8", "ppo.hidden=[32]",
            "amp.hidden=[32]", "amp.batch_size=16", "amp.updates_per_iteration=1", "amp.replay_size=1000"]
    cfg = Config.load(overrides=tiny)
    a = Trainer(cfg, tmp_path / "a")
    assert a.loop is not None and isinstance(a.obs, torch.Tensor)
    for _ in range(2):
        a.train_iteration()
    state = copy.deepcopy(a.state_dict())  # (the live tensors go on training)
    rows_a = [a.train_iteration() for _ in range(2)]
    b = Trainer(Config.load(overrides=tiny), tmp_path / "b")
    b.load_state_dict(state)
    rows_b = [b.train_iteration() for _ in range(2)]
    for ra, rb in zip(rows_a, rows_b):
        for k in ("policy_loss", "style_reward", "task_reward", "disc_loss", "episodes_ended"):
            assert ra[k] == pytest.approx(rb[k], rel=1e-6, abs=1e-9), k
    # a checkpoint of either loop continues on the other (a GPU run resumed on a CPU, and back)
    host = Trainer(Config.load(overrides=[*tiny, "env.warp_loop=host"]), tmp_path / "c")
    host.load_state_dict(copy.deepcopy(b.state_dict()))
    assert host.loop is None and np.isfinite(host.train_iteration()["policy_loss"])
    again = Trainer(Config.load(overrides=tiny), tmp_path / "d")
    again.load_state_dict(copy.deepcopy(host.state_dict()))
    assert np.array_equal(again.loop.episode_step.numpy(), host.env.episode_step)
    np.testing.assert_allclose(again.loop.direction.numpy(), host.env.task.direction, atol=1e-6)
    assert np.isfinite(again.train_iteration()["policy_loss"])


def test_the_device_loop_refuses_what_it_does_not_run():
    env = build_env(Config.load(overrides=[*SETS, "task.name=location"]))
    with pytest.raises(ConfigError, match="warp_loop=host"):
        make_device_loop(env, Config.load(overrides=[*SETS, "task.name=location", "env.warp_loop=device"]), "cpu")
    with pytest.raises(ConfigError, match="backend=warp"):
        make_device_loop(None, Config.load(overrides=["env.warp_loop=device"]), "cpu")
    # auto: the host loop on Warp's CPU device (the device loop is for a GPU the learner shares)
    assert make_device_loop(env, Config.load(overrides=[*SETS, "task.name=location"]), "cpu") is None


def test_the_device_loop_ends_roll_started_episodes_where_the_host_env_does(fixtures):
    """auto early termination on the device: the roll's exemption from the fall rule lasts until the clip
    ends, as on the host (CharacterEnv.termination_enabled), for every mix of clip, start time and step."""
    clips = [str(fixtures / f"deepmimic/motions/humanoid3d_{c}.txt") for c in ("roll", "walk")]
    cfg = Config.load(overrides=[*SETS, "motion.clips=" + str(clips).replace("'", '"')])
    env = build_env(cfg, seed=0)
    env.reset(seed=0)
    loop = DeviceLoop(env, seed=0, steps_per_rollout=8)
    assert env.clip_contact_rich.tolist() == [True, False]
    roll = env.motion_lib.lengths[0]
    for mid, left, step in [(0, 10.5, 10), (0, 10.5, 11), (0, 3.5, 6), (1, 10.5, 6), (-1, 10.5, 6), (0, 0.0, 1)]:
        env.reset_motion_id[:], env.reset_time[:], env.episode_step[:] = mid, roll - left * env.dt, step
        loop.pull()
        host = env.termination_enabled()
        assert host.tolist() == [mid != 0 or step > left] * N, (mid, left, step)
        assert loop._termination_enabled().cpu().numpy().tolist() == host.tolist(), (mid, left, step)
    env.reset_time[:] = 0.25
    loop.pull()
    loop.reset_time.fill_(0.75)
    loop.push()  # the device's start times reach the host's checkpoint
    assert env.reset_time.tolist() == [0.75] * N
