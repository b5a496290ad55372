"""``env.warp_loop=device``: the embedded trainer's env loop with no host round trip per control step.

With ``env.backend=warp`` the physics is batched on the Warp device, but :class:`~amprl.env.warp_env.
WarpCharacterEnv` computes observations, Φ, rewards, terminations and resets on the host (numpy,
every task), copying the state off the device after each control step. :class:`DeviceLoop` keeps all
of it on the device as torch tensors over the simulator's own arrays (``wp.to_torch``, no copies):

* **step**: actions → PD targets written into ``ctrl`` → ``sim_substeps`` × (``step2``, ``step1``) →
  Φ history, the task's goal timers and reward, falls (the contact list scattered onto the worlds),
  non-finite state (``unstable``), truncation at the time limit → observation;
* **resets** of the envs that ended, with no host sync: each takes the next row of a pool of reference
  states kept on the device (the rows by a running count, as the host path takes them in env order),
  or the standing pose with ``env.default_pose_prob``; the task draws its goals with a device generator;
  then one ``step1`` for all worlds (a world not reset recomputes the same kinematics) and the observation
  once more for all worlds: the price of not knowing, without a sync, which worlds reset;
* **once per rollout** (:meth:`prepare`, :meth:`finish`): the pool is refilled when half of it is used,
  on the device (:class:`~amprl.env.device_library.DeviceMotionLibrary`: clips by weight, uniform
  times, interpolated states, forward kinematics, the host's clamping and floor lift, Φ history), the
  ended episodes' statistics come back, and the checks the host path makes per step are made: NaN
  actions (``env.action_nan``), contact-buffer overflow.

Supports the style and heading tasks; the other tasks' objects (ball, targets, platforms)
run with ``env.warp_loop=host``. The numbers are the host path's, float32: the device loop's test holds
every step's observation, Φ, reward and termination to the host functions on the same state.
Checkpoints go through the host env (:meth:`push` / :meth:`pull`), so a run resumes exactly, on either loop.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from amprl import seeds
from amprl.env.device_features import DeviceFeatures, heading_reward, unyaw, heading_cos_sin
from amprl.errors import AmprlError, ConfigError
from amprl.features import amp_features
from amprl.env.device_library import DeviceMotionLibrary
from amprl.state import state_from_qpos_qvel

SUPPORTED_TASKS = ("style", "heading")
# reset-state pool rows per env and control step of a rollout; refilled when half used, so a rollout wraps
# around it (reusing states: reused_reset_states) only if its episodes average under 8 control steps
POOL_ITERATIONS = 0.25


def same_device(a: torch.device, b: torch.device) -> bool:
    a, b = torch.device(a), torch.device(b)
    return a.type == b.type and (a.type == "cpu" or (a.index or 0) == (b.index or 0))


def make_device_loop(env, cfg, learner_device, terminator=None) -> "DeviceLoop | None":
    """The device loop ``cfg.env.warp_loop`` asks for, or None for the host loop. ``auto``: the device loop
    on a GPU Warp device the policy (``learner_device``) shares, for the tasks it runs; ``device``: the
    device loop or a one-line error saying why not. ``terminator``: the driver's style termination."""
    mode = cfg.env.warp_loop
    if cfg.env.backend != "warp":
        if mode == "device":
            raise ConfigError("env.warp_loop=device needs env.backend=warp")
        return None
    dev = env._state["qpos"].device
    if mode == "host" or (mode == "auto" and (dev.type == "cpu" or not same_device(dev, learner_device))):
        return None
    if not same_device(dev, learner_device):
        raise ConfigError(f"env.warp_loop=device: the env is on {dev} and the policy on {learner_device}; "
                          f"train with --device {dev} (and train.rollout_policy=device)")
    if cfg.task.name not in SUPPORTED_TASKS:
        if mode == "auto":
            return None
        raise ConfigError(f"env.warp_loop=device runs the {' and '.join(SUPPORTED_TASKS)} tasks, not "
                          f"{cfg.task.name!r}: set env.warp_loop=host")
    return DeviceLoop(env, seed=seeds.stream(cfg.train.seed, seeds.DEVICE_LOOP), steps_per_rollout=cfg.train.steps_per_iteration,
                      terminator=terminator)


class DeviceLoop:
    def __init__(self, env, seed: int, steps_per_rollout: int, terminator=None):
        self.env = env
        st, d, wp = env._state, env.d, env.wp
        self.device = dev = st["qpos"].device
        self.f = DeviceFeatures(env, dev)
        self.qpos, self.qvel, self.act, self.qacc_ws, self.ctrl, self.time = (
            st[k] for k in ("qpos", "qvel", "act", "qacc_warmstart", "ctrl", "time"))
        self.xpos, self.xquat, self.cvel = (wp.to_torch(getattr(d, k)) for k in ("xpos", "xquat", "cvel"))
        self.con_geom, self.con_world, self.nacon = (wp.to_torch(a) for a in (d.contact.geom, d.contact.worldid, d.nacon))
        t = lambda a, dtype=torch.float32: torch.as_tensor(np.asarray(a), dtype=dtype, device=dev)  # noqa: E731
        c, n = env.character, env.num_envs
        self.n = n
        self.action_mid, self.action_half = t(env.action_mid), t(env.action_half)
        self.ctrl_order = t(env._ctrl_order, torch.int64)
        self.fall_pair = t(env.fall_pair, torch.bool)
        self.contact_rich = t(env.clip_contact_rich, torch.bool)
        self.clip_lengths = t(env.motion_lib.lengths, torch.float64)
        self.neutral_qpos = t(env._neutral)
        neutral = state_from_qpos_qvel(c, env._neutral[None], np.zeros((1, c.nv)))
        self.neutral_phi = t(amp_features(c, neutral, env.world_root)[0])
        self.gen = torch.Generator(device=dev).manual_seed(seed)
        self._arange_contacts = torch.arange(len(self.con_world), device=dev)
        self._worst = torch.zeros((), dtype=torch.int64, device=dev)  # most contacts of one step
        self._nan_actions = torch.zeros((), dtype=torch.int64, device=dev)
        self.reused_reset_states = 0
        self.terminator = None if terminator is None else terminator.to(dev)  # style termination, in the step
        self.motions = DeviceMotionLibrary(env.motion_lib, env, dev)
        env.pool_size = max(env.pool_size, math.ceil(POOL_ITERATIONS * steps_per_rollout * n))  # (the next refill's)
        self.pool_next = torch.zeros((), dtype=torch.int64, device=dev)
        self.pull()  # (the host reset's pool to start with; refills are drawn on the device)

    # ------------------------------------------------------------------------------- host ↔ device
    def pull(self) -> None:
        """Take the host env's buffers (after its reset or a checkpoint load) onto the device."""
        e, t = self.env, lambda a, dtype=torch.float32: torch.as_tensor(np.asarray(a), dtype=dtype, device=self.device)
        self.episode_step = t(e.episode_step, torch.int64)
        self.episode_return = t(e.episode_task_return)
        self.amp_hist = t(e.amp_hist)
        self.reset_motion_id = t(e.reset_motion_id, torch.int64)
        self.reset_time = t(e.reset_time, torch.float64)
        if e._pool is None:
            self._refill()
        else:
            self._upload_pool()
            self.pool_next.fill_(e._pool_next)
        if e.task.name == "heading":
            self.direction, self.speed, self.timer = t(e.task.direction), t(e.task.speed), t(e.task.timer, torch.int64)

    def _upload_pool(self) -> None:
        qpos, qvel, hist, mids, times = self.env._pool
        t = lambda a, dtype=torch.float32: torch.as_tensor(a, dtype=dtype, device=self.device)  # noqa: E731
        self.pool = (t(qpos), t(qvel), t(hist), t(mids, torch.int64))
        self.pool_times = t(times, torch.float64)
        self.pool_size = len(qpos)

    def _refill(self) -> None:
        """A new pool of reference states, drawn on the device (:class:`DeviceMotionLibrary`): the host
        env's :meth:`~amprl.env.env.CharacterEnv._refill_pool` with the loop's generator."""
        e, lib = self.env, self.motions
        H, dt = e.cfg.num_amp_obs_steps, e.dt
        mids = lib.sample_motions(e.pool_size, self.gen)
        times = lib.sample_times(mids, self.gen, tail=(H - 1) * dt) + (H - 1) * dt
        qpos, qvel, hist = lib.reset_states_at(mids, times, H, dt, e.cfg.reset_max_dof_vel)
        self.pool, self.pool_times, self.pool_size = (qpos, qvel, hist, mids), times, len(mids)
        self.pool_next.zero_()

    def push(self) -> None:
        """Write the device loop's state into the host env (for its checkpoint, rendering, tools)."""
        e = self.env
        e.wp.synchronize_device(e.device)
        e.episode_step[:] = self.episode_step.cpu().numpy()
        e.episode_task_return[:] = self.episode_return.cpu().numpy()
        e.amp_hist[:] = self.amp_hist.cpu().numpy()
        e.reset_motion_id[:] = self.reset_motion_id.cpu().numpy()
        e.reset_time[:] = self.reset_time.cpu().numpy()
        qpos, qvel, hist, mids = (a.cpu().numpy() for a in self.pool)
        e._pool = (qpos.astype(np.float64), qvel.astype(np.float64), hist, mids, self.pool_times.cpu().numpy())
        e._pool_next = int(self.pool_next)
        if e.task.name == "heading":
            e.task.direction[:], e.task.speed[:] = self.direction.cpu().numpy(), self.speed.cpu().numpy()
            e.task.timer[:] = self.timer.cpu().numpy()
        e._read_device()

    # ------------------------------------------------------------------------------- once per rollout
    def prepare(self) -> None:
        """Before a rollout: a new reference-state pool (on the device) when half of it is used."""
        used = int(self.pool_next)
        if used >= self.pool_size // 2:
            self.reused_reset_states += max(0, used - self.pool_size)
            self._refill()

    def finish(self) -> None:
        """After a rollout: the checks the host path makes at every step."""
        worst, nan = int(self._worst), int(self._nan_actions)
        if worst > len(self.con_world):
            raise AmprlError(f"backend=warp: {worst} contacts, more than the {len(self.con_world)} allocated; "
                             "raise env.warp_contacts_per_env")
        if nan and self.env.cfg.action_nan == "reject":
            raise AmprlError(f"{nan} actions of this rollout were NaN/inf (set env.action_nan=zero to replace them by 0)")
        self._nan_actions.zero_()

    # ------------------------------------------------------------------------------- per step
    def observe(self) -> torch.Tensor:
        body = self.f.body_obs(self.xpos, self.xquat, self.cvel)
        if self.env.task.name != "heading":
            return body
        c, s = heading_cos_sin(self.qpos[:, 3:7])
        d3 = torch.cat([self.direction, torch.zeros_like(self.speed)[:, None]], dim=1)
        goal = torch.cat([unyaw(c, s, d3)[:, :2], self.speed[:, None]], dim=1)
        return torch.cat([body, goal], dim=1)

    def _falls(self) -> torch.Tensor:
        nacon = self.nacon[0].long()
        self._worst = torch.maximum(self._worst, nacon)
        g = self.con_geom.long().clamp(0, len(self.fall_pair) - 1)  # (rows past nacon hold stale ids)
        hit = self.fall_pair[g[:, 0], g[:, 1]] & (self._arange_contacts < nacon)
        world = self.con_world.long().clamp(0, self.n - 1)
        return torch.zeros(self.n, device=self.device).index_add_(0, world, hit.float()) > 0

    def _termination_enabled(self) -> torch.Tensor:
        mode = self.env.cfg.early_termination
        if mode == "auto":
            mid = self.reset_motion_id.clamp(min=0)  # the host env's rule (CharacterEnv.termination_enabled)
            in_clip = self.episode_step * self.env.dt < self.clip_lengths[mid] - self.reset_time
            return ~((self.reset_motion_id >= 0) & self.contact_rich[mid] & in_clip)
        return torch.full((self.n,), bool(mode), device=self.device)

    def _physics(self, actions: torch.Tensor) -> None:
        bad = ~torch.isfinite(actions)
        self._nan_actions += bad.any(dim=1).sum()
        a = torch.where(bad, torch.zeros_like(actions), actions).clamp(-1.0, 1.0)
        self.ctrl.copy_((self.action_mid + a * self.action_half)[:, self.ctrl_order])
        e = self.env
        with e.wp.ScopedDevice(e.device):
            for _ in range(e.cfg.sim_substeps):
                e.mjw.step2(e.m, e.d)
                e.mjw.step1(e.m, e.d)

    def step(self, actions: torch.Tensor):
        """One control step of every env from ``actions [N, A]`` (on the device) → ``(obs, next_obs, reward,
        terminated, truncated, amp_obs, length, task_return)``: ``obs`` with ended envs reset, ``next_obs``
        before the reset; ``length`` and ``task_return`` of every env's episode up to this step."""
        self._physics(actions)
        self.episode_step += 1
        phi = self.f.amp_features(self.qpos, self.qvel, self.xpos)
        self.amp_hist = torch.cat([self.amp_hist[:, 1:], phi[:, None]], dim=1)
        reward = self._task_step()
        unstable = ~(torch.isfinite(self.qpos).all(dim=1) & torch.isfinite(self.qvel).all(dim=1))
        reward = torch.where(unstable, torch.zeros_like(reward), reward)
        self.episode_return += reward
        cfg = self.env.cfg
        terminated = unstable | (self._falls() & self._termination_enabled()
                                 & (self.episode_step > cfg.termination_grace_steps))
        truncated = (self.episode_step >= self.env.time_limit) & ~terminated
        next_obs = self.observe()
        next_obs = torch.where(unstable[:, None], torch.zeros_like(next_obs), next_obs)
        amp_obs = self.amp_hist.reshape(self.n, -1)
        done = terminated | truncated
        if self.terminator is not None:  # episodes whose style stayed low end as falls do
            end = self.terminator.end_mask(amp_obs, done)
            terminated, done = terminated | end, done | end
        length, ret = self.episode_step.clone(), self.episode_return.clone()
        self._reset(done)
        obs = torch.where(done[:, None], self.observe(), next_obs)
        return obs, next_obs, reward, terminated, truncated, amp_obs, length, ret

    def _reset(self, done: torch.Tensor) -> None:
        k = done.long()
        slot = (self.pool_next + torch.cumsum(k, 0) - k) % self.pool_size
        self.pool_next += k.sum()
        default = torch.rand(self.n, generator=self.gen, device=self.device) < self.env.cfg.default_pose_prob
        p_qpos, p_qvel, p_hist, p_mid = (a[slot] for a in self.pool)
        qpos = torch.where(default[:, None], self.neutral_qpos, p_qpos)
        qvel = torch.where(default[:, None], torch.zeros_like(p_qvel), p_qvel)
        hist = torch.where(default[:, None, None], self.neutral_phi, p_hist)
        m = done[:, None]
        self.qpos.copy_(torch.where(m, qpos, self.qpos))
        self.qvel.copy_(torch.where(m, qvel, self.qvel))
        for a in (self.qacc_ws, self.ctrl, self.act):
            a.masked_fill_(m, 0.0)
        self.time.masked_fill_(done, 0.0)
        self.reset_motion_id = torch.where(done, torch.where(default, -1, p_mid), self.reset_motion_id)
        self.reset_time = torch.where(done, self.pool_times[slot], self.reset_time)
        self.episode_step.masked_fill_(done, 0)
        self.episode_return.masked_fill_(done, 0.0)
        self.amp_hist = torch.where(done[:, None, None], hist, self.amp_hist)
        if self.env.task.name == "heading":
            self._sample_goals(done)
        e = self.env
        with e.wp.ScopedDevice(e.device):
            e.mjw.step1(e.m, e.d)

    # ------------------------------------------------------------------------------- the heading task
    def _sample_goals(self, due: torch.Tensor) -> None:
        """:meth:`amprl.tasks.heading.HeadingTask.sample_goal` and the resampling timer, for envs ``due``."""
        cfg, g, dev = self.env.task.cfg, self.gen, self.device
        theta = (2 * torch.rand(self.n, generator=g, device=dev) - 1) * math.pi
        speed = cfg.speed_min + (cfg.speed_max - cfg.speed_min) * torch.rand(self.n, generator=g, device=dev)
        timer = torch.randint(cfg.resample_steps_min, cfg.resample_steps_max + 1, (self.n,), generator=g, device=dev)
        self.direction = torch.where(due[:, None], torch.stack([torch.cos(theta), torch.sin(theta)], 1), self.direction)
        self.speed = torch.where(due, speed, self.speed)
        self.timer = torch.where(due, timer, self.timer)

    def _task_step(self) -> torch.Tensor:
        if self.env.task.name != "heading":
            return torch.zeros(self.n, device=self.device)
        self.timer -= 1
        self._sample_goals(self.timer <= 0)
        com_vel = self.f.com_vel(self.xpos, self.xquat, self.cvel)
        return heading_reward(self.direction, self.speed, com_vel, zero_unless_advancing=True)
