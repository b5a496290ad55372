"""CharacterEnv: N characters in one process (one MjModel, one MjData each), stepped together.

Per control step (30 Hz) each env runs ``sim_substeps`` physics steps of the model's timestep
(1/240 s: 8 substeps), as ``mj_step2`` then ``mj_step1``, so that after the last substep the
kinematics, contacts and body velocities in MjData belong to the *current* state (a plain
``mj_step`` leaves them one substep stale) at the cost of no extra physics work. The per-env
Python work is only: set ``ctrl``, step, copy a few arrays. Observations, Φ, rewards and
termination are numpy over all envs.

Actions are PD targets, one per DoF, normalised: ``a ∈ [-1, 1]`` maps linearly onto the joint's
range, ``target = mid + a · half_range`` (``a = 0`` is the middle of the range). Values outside
[-1, 1] are clipped; NaN actions raise (or become 0 with ``action_nan: zero``).

Episodes end by **termination** (a non-foot body touched the ground after the grace period, or
the simulator became unstable) or by **truncation** (time limit); the flags are separate, and
``info["final_obs"]`` holds the last observation of every env that ended, for bootstrapping.
Ended envs are reset at once (reference state initialisation) and their new observation returned
(``auto_reset=False`` leaves that to the caller: ``reset_envs(ids)``).
"""

from __future__ import annotations

import mujoco
import numpy as np

from amprl import rotations as rot
from amprl.character import Character, load_character
from amprl.config import EnvConfig, TaskConfig
from amprl.env.falls import fall_rules
from amprl.env.observations import body_linear_velocity, body_obs_dim, policy_body_obs
from amprl.env.reset_states import reference_reset_states
from amprl.errors import AmprlError, ConfigError
from amprl.features import amp_feature_dim, amp_features
from amprl.motion.library import MotionLibrary
from amprl.state import KinematicState, kinematic_state
from amprl.tasks import make_task


class CharacterEnv:
    def __init__(self, cfg: EnvConfig, task_cfg: TaskConfig, motion_lib: MotionLibrary, seed: int = 0,
                 character: Character | None = None, auto_reset: bool = True):
        self.cfg = cfg
        self.auto_reset = auto_reset
        self.character = character or load_character()
        if motion_lib.character.spec.name != self.character.spec.name:
            raise AmprlError(f"motion library is for '{motion_lib.character.spec.name}', env for '{self.character.spec.name}'")
        if cfg.world_root is not None and motion_lib.world_root != cfg.world_root:
            raise AmprlError(f"the motion library's Φ has world_root={motion_lib.world_root}, the env has "
                             f"env.world_root={cfg.world_root}: build the library with the env's config")
        self.motion_lib = motion_lib
        self.world_root = motion_lib.world_root  # (an EnvConfig outside a Config leaves it None: the library's)
        self.task = make_task(task_cfg)
        self.rng = np.random.default_rng(seed)
        self.num_envs = cfg.num_envs
        # The time limit in force (control steps): cfg.episode_steps, or the curriculum's value the driver
        # sets before each rollout (amprl.env.curriculum).
        self.time_limit = cfg.episode_steps
        c = self.character

        spec = mujoco.MjSpec.from_file(str(c.xml_path))
        self.task.build(spec)
        self.model = spec.compile()
        m = self.model
        self.num_bodies = c.model.nbody - 1
        for b in range(1, c.model.nbody):
            if m.body(b).name != c.model.body(b).name:
                raise AmprlError("task objects must be added after the character's bodies")
        self.dt = m.opt.timestep * cfg.sim_substeps
        if abs(self.dt * cfg.control_hz - 1.0) > 1e-6:
            raise ConfigError(
                f"sim_substeps × timestep = {self.dt:.6f} s does not match control_hz {cfg.control_hz} "
                f"(timestep {m.opt.timestep:.6f} s); pick sim_substeps = {1 / (cfg.control_hz * m.opt.timestep):.3f}"
            )
        self.datas = [mujoco.MjData(m) for _ in range(self.num_envs)]

        # Action mapping (per DoF), and DoF → actuator order for ctrl.
        self.action_dim = c.num_dof
        self.action_mid = 0.5 * (c.dof_low + c.dof_high)
        self.action_half = 0.5 * (c.dof_high - c.dof_low)
        self._ctrl_order = c.actuator_dof  # ctrl[a] = target[actuator_dof[a]]

        # fall_pair[g1, g2]: a contact between these two geoms ends the episode (amprl.env.falls)
        self.fall_pair, self.clip_contact_rich = fall_rules(c, m, self.task.ground_geoms(m), cfg.fall_contact_bodies,
                                                            motion_lib)
        self._body_mass = m.body_mass[1 : c.model.nbody].copy()
        self._body_ipos = m.body_ipos[1 : c.model.nbody].copy()
        self._pool: tuple | None = None
        self._pool_next = 0
        self.pool_size = max(1024, 4 * self.num_envs)  # reference states drawn per refill of the reset pool
        self._neutral = c.neutral_qpos()

        self._allocate_state()
        self.task.bind(self)
        self.obs_dim = body_obs_dim(self.num_bodies) + self.task.goal_dim
        self._all_ids = np.arange(self.num_envs)
        self.amp_obs_dim = cfg.num_amp_obs_steps * self.amp_dim

    def _allocate_state(self) -> None:
        """State buffers, refreshed from MjData after every step / reset."""
        c, m, cfg = self.character, self.model, self.cfg
        n, nb = self.num_envs, self.num_bodies
        self.qpos = np.zeros((n, m.nq))
        self.qvel = np.zeros((n, m.nv))
        self.xpos = np.zeros((n, nb, 3))
        self.xquat = np.zeros((n, nb, 4))
        self.cvel = np.zeros((n, nb, 6))
        self.fallen = np.zeros(n, dtype=bool)
        self.unstable = np.zeros(n, dtype=bool)
        self.sim_time = np.zeros(n)
        self.reset_motion_id = np.zeros(n, dtype=np.int64)  # clip and time each episode started from
        self.reset_time = np.zeros(n)
        self.episode_step = np.zeros(n, dtype=np.int64)
        self.episode_task_return = np.zeros(n)
        self.amp_dim = amp_feature_dim(c)
        self.amp_hist = np.zeros((n, cfg.num_amp_obs_steps, self.amp_dim), dtype=np.float32)

    # ------------------------------------------------------------------------------- state I/O
    def _read(self, ids) -> None:
        """Copy the state of envs ``ids`` out of MjData and update their fall / stability flags."""
        nb1 = self.num_bodies + 1
        contacts, counts = [], np.zeros(len(ids), dtype=np.int64)
        for k, i in enumerate(ids):
            d = self.datas[i]
            self.qpos[i] = d.qpos
            self.qvel[i] = d.qvel
            self.xpos[i] = d.xpos[1:nb1]
            self.xquat[i] = d.xquat[1:nb1]
            self.cvel[i] = d.cvel[1:nb1]
            if d.ncon:
                contacts.append(d.contact.geom)
                counts[k] = d.ncon
            # MuJoCo resets an MjData whose accelerations blow up (mjWARN_BADQACC), time included.
            if d.time < self.sim_time[i]:
                self.unstable[i] = True
            self.sim_time[i] = d.time
        ids = np.asarray(ids)
        self.fallen[ids] = False
        if contacts:
            g = np.concatenate(contacts)
            hit = self.fall_pair[g[:, 0], g[:, 1]]
            self.fallen[np.repeat(ids, counts)[hit]] = True

    def _com_and_xipos(self, idx=slice(None)) -> tuple[np.ndarray, np.ndarray]:
        """Character centre of mass ``[n, 3]`` (= MuJoCo's subtree_com of the root, the point cvel
        refers to) and body centres of mass ``[n, B, 3]``, from the body frames (no extra copy)."""
        xipos = self.xpos[idx] + rot.rotate(self.xquat[idx], self._body_ipos)
        return np.einsum("nbi,b->ni", xipos, self._body_mass) / self._body_mass.sum(), xipos

    @property
    def com(self) -> np.ndarray:
        return self._com_and_xipos()[0]

    @property
    def com_vel(self) -> np.ndarray:
        """Centre-of-mass velocity of each character ``[N, 3]`` (instantaneous, m/s)."""
        com, xipos = self._com_and_xipos()
        v = body_linear_velocity(xipos, self.cvel, com)
        return np.einsum("nbi,b->ni", v, self._body_mass) / self._body_mass.sum()

    def body_linear_velocity(self, body_ids) -> np.ndarray:
        """World linear velocity ``[N, len(body_ids), 3]`` of the origins of character bodies ``body_ids``
        (MuJoCo body ids, 1 = root), from cvel and the centre of mass."""
        idx = np.asarray(body_ids) - 1
        return body_linear_velocity(self.xpos[:, idx], self.cvel[:, idx], self.com)

    def kinematic_state(self, idx=slice(None)) -> KinematicState:
        return kinematic_state(self.character, self.qpos[idx], self.qvel[idx],
                               self.xpos[idx][:, self.character.key_body_ids - 1])

    def amp_features(self, idx=slice(None)) -> np.ndarray:
        return amp_features(self.character, self.kinematic_state(idx), self.world_root)

    def observe(self, idx=slice(None)) -> np.ndarray:
        com, _ = self._com_and_xipos(idx)
        body = policy_body_obs(self.xpos[idx], self.xquat[idx], self.cvel[idx], com, self.world_root)
        goal = self.task.goal_obs(self)[idx]
        return np.concatenate([body, goal.astype(np.float32)], axis=1)

    # ------------------------------------------------------------------------------- reset
    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
            self._pool = None
        self._reset_envs(np.arange(self.num_envs))
        return self.observe(), {"amp_obs": self.amp_hist.reshape(self.num_envs, -1).copy()}

    def _refill_pool(self) -> None:
        """Draw a batch of reference states (clip by weight, uniform time) for the coming resets."""
        H, dt = self.cfg.num_amp_obs_steps, self.dt
        mids = self.motion_lib.sample_motions(self.pool_size, self.rng)
        times = self.motion_lib.sample_times(mids, self.rng, tail=(H - 1) * dt) + (H - 1) * dt
        self._pool = (*self.reset_states_at(mids, times), mids, times)
        self._pool_next = 0

    def reset_states_at(self, mids: np.ndarray, times: np.ndarray):
        """Reset states at ``times`` of clips ``mids``: (qpos, qvel, Φ history ``[k, H, Φ]``), made safe to start
        from (:func:`amprl.env.reset_states.reference_reset_states`)."""
        return reference_reset_states(self.character, self.motion_lib, mids, times, self.cfg.num_amp_obs_steps, self.dt,
                                      self.cfg.reset_max_dof_vel, self.world_root)

    def _take_reset_states(self, n: int):
        parts = []
        while n > 0:
            if self._pool is None or self._pool_next >= len(self._pool[0]):
                self._refill_pool()
            j = self._pool_next
            take = min(n, len(self._pool[0]) - j)
            parts.append([a[j : j + take] for a in self._pool])
            self._pool_next += take
            n -= take
        return [np.concatenate(x) for x in zip(*parts)]

    def _reset_envs(self, ids: np.ndarray) -> None:
        c, cfg = self.character, self.cfg
        n = len(ids)
        qpos, qvel, hist, mids, times = self._take_reset_states(n)
        default = self.rng.random(n) < cfg.default_pose_prob
        self.reset_motion_id[ids] = np.where(default, -1, mids)  # -1: the default standing pose
        self.reset_time[ids] = times
        if default.any():
            qpos[default] = self._neutral
            qvel[default] = 0.0
        for k, i in enumerate(ids):
            d = self.datas[i]
            mujoco.mj_resetData(self.model, d)
            d.qpos[: c.nq] = qpos[k]
            d.qvel[: c.nv] = qvel[k]
            self.sim_time[i] = 0.0
        self.qpos[ids, : c.nq] = qpos
        self.qvel[ids, : c.nv] = qvel
        self.task.reset(self, ids)
        for i in ids:
            mujoco.mj_forward(self.model, self.datas[i])
        self._read(ids)
        self.unstable[ids] = False
        self.episode_step[ids] = 0
        self.episode_task_return[ids] = 0.0
        if default.any():
            hist[default] = self.amp_features(ids[default])[:, None, :]
        self.amp_hist[ids] = hist

    def set_state(self, env_id: int, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Put env ``env_id`` in a given character state (for tests and tools) and refresh buffers."""
        d = self.datas[env_id]
        d.qpos[: len(qpos)] = qpos
        d.qvel[: len(qvel)] = qvel
        mujoco.mj_forward(self.model, d)
        self._read([env_id])
        self.amp_hist[env_id] = self.amp_features([env_id])[0]

    # ------------------------------------------------------------------------------- step
    def _check_actions(self, actions) -> np.ndarray:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, self.action_dim):
            raise AmprlError(f"actions must have shape [{self.num_envs}, {self.action_dim}] (num_envs, DoF), got {list(a.shape)}")
        bad = ~np.isfinite(a)
        if bad.any():
            if self.cfg.action_nan == "reject":
                envs = np.flatnonzero(bad.any(axis=1)).tolist()
                raise AmprlError(f"actions contain NaN/inf for env(s) {envs[:10]}; the step was not taken "
                                 "(set env.action_nan=zero to replace them by 0)")
            a = np.where(bad, 0.0, a)
        return np.clip(a, -1.0, 1.0)

    def step(self, actions):
        """→ ``obs [N, obs_dim], task_reward [N], terminated [N], truncated [N], info``.

        ``info["amp_obs"]`` ``[N, num_amp_obs_steps·Φ]``: the transition just taken (oldest state
        first), from before any reset; ``info["final_obs"]``: last observation of ended envs
        (rows of the others are zeros); ``info["episodes"]``: stats of the episodes that ended."""
        a = self._check_actions(actions)
        targets = self.action_mid + a * self.action_half
        self._simulate(targets[:, self._ctrl_order])
        self.episode_step += 1
        self.amp_hist[:, :-1] = self.amp_hist[:, 1:]
        self.amp_hist[:, -1] = self.amp_features()
        self.task.post_step(self)
        reward = self.task.reward(self)
        self.episode_task_return += reward
        cfg = self.cfg
        terminated = self.unstable.copy()
        terminated |= self.fallen & self.termination_enabled() & (self.episode_step > cfg.termination_grace_steps)
        task_end, task_cut = self.task.terminated(self), self.task.truncated(self)
        if task_end is not None:
            terminated |= task_end
        truncated = (self.episode_step >= self.time_limit) & ~terminated
        if task_cut is not None:
            truncated |= task_cut & ~terminated
        obs = self.observe()
        info = {"amp_obs": self.amp_hist.reshape(self.num_envs, -1).copy()}
        done = np.flatnonzero(terminated | truncated)
        if len(done):
            final = np.zeros_like(obs)
            final[done] = obs[done]
            info["final_obs"] = final
            info["episodes"] = {
                "env_ids": done,
                "length": self.episode_step[done].copy(),
                "task_return": self.episode_task_return[done].copy(),
                "normalized_task_return": self.episode_task_return[done] / self.time_limit,
                "terminated": terminated[done].copy(),
                "unstable": self.unstable[done].copy(),
            }
            if self.auto_reset:
                self._reset_envs(done)
                obs[done] = self.observe(done)
        return obs, reward, terminated, truncated, info

    def _simulate(self, ctrl: np.ndarray) -> None:
        """One control step of physics for every env with actuator controls ``ctrl`` ``[N, nu]``, then
        the state buffers refreshed (``_read``). The backend's part of :meth:`step`."""
        m, sub = self.model, self.cfg.sim_substeps
        step1, step2 = mujoco.mj_step1, mujoco.mj_step2
        for i, d in enumerate(self.datas):
            d.ctrl[:] = ctrl[i]
            for _ in range(sub):
                step2(m, d)
                step1(m, d)
        self._read(self._all_ids)

    def termination_enabled(self) -> np.ndarray:
        """Per env: does touching the ground with a non-foot body end the current episode now?

        Under ``auto``, an episode started from a contact-rich clip (roll) may touch the ground until that clip,
        played on from where the episode began, would have ended; from then on the fall rule holds as for
        every other episode. (Exempting the whole episode let a policy crawl: on obstacles it earned its
        task return lying down in the episodes that began in the roll, and fell in all the others; retired,
        docs/changelog.md.)"""
        mode = self.cfg.early_termination
        if mode == "auto":
            mid = np.maximum(self.reset_motion_id, 0)
            in_clip = self.episode_step * self.dt < self.motion_lib.lengths[mid] - self.reset_time
            return ~((self.reset_motion_id >= 0) & self.clip_contact_rich[mid] & in_clip)
        return np.full(self.num_envs, bool(mode))

    def end_episodes(self, ids) -> tuple[np.ndarray, dict]:
        """End the episodes of envs ``ids`` now, as terminated (a driver's decision, e.g. style termination),
        and reset them: (their new observations, the ended episodes' stats as in ``info["episodes"]``)."""
        ids = np.asarray(ids, dtype=np.int64)
        stats = {"env_ids": ids, "length": self.episode_step[ids].copy(),
                 "task_return": self.episode_task_return[ids].copy(),
                 "normalized_task_return": self.episode_task_return[ids] / self.time_limit,
                 "terminated": np.ones(len(ids), dtype=bool), "unstable": np.zeros(len(ids), dtype=bool)}
        return self.reset_envs(ids), stats

    def reset_envs(self, ids) -> np.ndarray:
        """Reset the given envs (reference state initialisation); returns their observations."""
        ids = np.asarray(ids, dtype=np.int64)
        self._reset_envs(ids)
        return self.observe(ids)

    # ------------------------------------------------------------------------------- checkpoint
    _STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION

    def state_dict(self) -> dict:
        """Everything needed to continue exactly: simulator states, buffers, RNG, RSI pool, task goals."""
        size = mujoco.mj_stateSize(self.model, self._STATE_SPEC)
        sim = np.zeros((self.num_envs, size))
        for i, d in enumerate(self.datas):
            mujoco.mj_getState(self.model, d, sim[i], self._STATE_SPEC)
        out = {
            "sim": sim, "amp_hist": self.amp_hist, "episode_step": self.episode_step,
            "episode_task_return": self.episode_task_return, "sim_time": self.sim_time,
            "reset_motion_id": self.reset_motion_id, "reset_time": self.reset_time,
            "rng": self.rng.bit_generator.state, "pool_next": self._pool_next,
            "task": {k: v for k, v in vars(self.task).items() if isinstance(v, np.ndarray)},
        }
        if self._pool is not None:
            out["pool"] = list(self._pool)
        return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in out.items()}

    def load_state_dict(self, s: dict) -> None:
        sim = np.asarray(s["sim"])
        if sim.shape[0] != self.num_envs:
            raise AmprlError(f"checkpoint has {sim.shape[0]} envs, this env has {self.num_envs}")
        for i, d in enumerate(self.datas):
            mujoco.mj_setState(self.model, d, sim[i], self._STATE_SPEC)
            mujoco.mj_step1(self.model, d)  # positions/velocities/contacts, as after a step
        self.amp_hist[:] = s["amp_hist"]
        self.episode_step[:] = s["episode_step"]
        self.episode_task_return[:] = s["episode_task_return"]
        self.reset_motion_id[:] = s["reset_motion_id"]
        self.reset_time[:] = s["reset_time"]
        self.rng.bit_generator.state = s["rng"]
        self._pool = tuple(np.asarray(a) for a in s["pool"]) if "pool" in s else None
        self._pool_next = int(s["pool_next"])
        for k, v in s["task"].items():
            getattr(self.task, k)[...] = v
        self.sim_time[:] = s["sim_time"]  # equal to the restored MjData times: no false instability
        self._read(self._all_ids)
