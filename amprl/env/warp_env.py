"""``env.backend: warp`` — the same :class:`~amprl.env.env.CharacterEnv` with its physics batched in
MuJoCo Warp (``mujoco-warp``, the ``warp`` extra): every env is one Warp world on ``env.warp_device``.

What runs where:

* **physics on the device**: PD targets are the position actuators' ctrl; each control step runs
  ``sim_substeps`` × (``step2``, ``step1``) for all worlds at once, the C backend's order, so
  positions, velocities and contacts after a step belong to the new state in both backends;
* **resets on the host**: reference-state init, the default pose and task objects are written into the
  host ``MjData`` of the envs being reset (the C backend's code), then uploaded to their worlds;
* **observations, Φ, rewards, termination on the host** (numpy, shared with the C backend): after each
  control step the state the env reads (qpos, qvel, body frames, cvel, contacts) is copied off the
  device. One copy per control step; on Warp's CPU device that is a memcpy.

That is the host loop (``env.warp_loop=host``); :mod:`amprl.env.device_loop` keeps all of it on the
device instead (the default on a GPU). On a GPU, Warp launches on torch's current stream, so that its
kernels and the torch ops on its arrays run in order.

A world whose state is no longer finite is flagged ``unstable`` (terminated and reset), as C MuJoCo's
own bad-acceleration reset is by the C backend. Checkpoints hold the same per-env MuJoCo state as the
C backend's (copied through the host ``MjData``), so a run can resume on either backend.
"""

from __future__ import annotations

import numpy as np

from amprl.env.env import CharacterEnv
from amprl.errors import AmprlError

STATE_FIELDS = ("qpos", "qvel", "act", "qacc_warmstart", "ctrl", "mocap_pos", "mocap_quat")


def import_warp():
    try:
        import mujoco_warp
        import warp
    except ImportError as e:
        raise AmprlError(f"env.backend=warp needs MuJoCo Warp: pip install 'amprl[warp]' ({e})") from None
    warp.config.quiet = True
    return warp, mujoco_warp


class WarpCharacterEnv(CharacterEnv):
    def __init__(self, cfg, task_cfg, motion_lib, seed: int = 0, character=None, auto_reset: bool = True):
        super().__init__(cfg, task_cfg, motion_lib, seed=seed, character=character, auto_reset=auto_reset)
        self.wp, self.mjw = import_warp()
        try:
            self.device = self.wp.get_device(cfg.warp_device)
        except Exception as e:  # (warp raises its own RuntimeError/ValueError kinds)
            raise AmprlError(f"env.warp_device={cfg.warp_device!r}: {e}") from None
        with self.wp.ScopedDevice(self.device):
            self.m = self.mjw.put_model(self.model)
            self.d = self.mjw.put_data(self.model, self.datas[0], nworld=self.num_envs,
                                       nconmax=cfg.warp_contacts_per_env, njmax=cfg.warp_constraints_per_env)
        self._nb1 = self.num_bodies + 1
        self._ctrl = np.zeros((self.num_envs, self.model.nu), dtype=np.float32)
        if self.device.is_cuda:
            # Warp's kernels on torch's stream, so that they and the torch ops on Warp's arrays (resets, the
            # device loop) run in one order without synchronising
            import torch

            self.wp.synchronize_device(self.device)
            self.wp.set_stream(self.wp.stream_from_torch(torch.cuda.current_stream(self.device.ordinal)), self.device)
        # torch views of the per-world state (no copy; on the device): resets scatter their rows into them
        self._state = {name: self.wp.to_torch(getattr(self.d, name)) for name in (*STATE_FIELDS, "time")}

    # ------------------------------------------------------------------------------- host ↔ device
    def _upload(self, ids) -> None:
        """Copy the host MjData of envs ``ids`` into their worlds (only those rows move), then recompute
        every world's position-dependent quantities (``step1``: a world not uploaded gets the values it had)."""
        import torch

        ids = np.asarray(ids, dtype=np.int64)
        if not len(ids):
            return
        at = torch.from_numpy(ids).to(self._state["qpos"].device)
        for name, view in self._state.items():
            rows = np.array([getattr(self.datas[i], name) for i in ids], dtype=np.float32)
            view[at] = torch.from_numpy(rows).to(view.device).reshape((len(ids), *view.shape[1:]))
        with self.wp.ScopedDevice(self.device):
            self.mjw.step1(self.m, self.d)

    def _download(self, ids) -> None:
        """Copy the worlds of envs ``ids`` into their host MjData (checkpoints, rendering, tools)."""
        import mujoco
        import torch

        ids = np.asarray(ids, dtype=np.int64)
        self.wp.synchronize_device(self.device)
        at = torch.from_numpy(ids).to(self._state["qpos"].device)
        values = {name: view[at].cpu().double().numpy() for name, view in self._state.items()}
        for k, i in enumerate(ids):
            d = self.datas[i]
            for name, v in values.items():
                if name == "time":
                    d.time = float(v[k])
                else:
                    getattr(d, name)[:] = v[k]
            mujoco.mj_step1(self.model, d)

    def _read_device(self) -> None:
        nb1, d = self._nb1, self.d
        self.qpos[:] = d.qpos.numpy()
        self.qvel[:] = d.qvel.numpy()
        self.xpos[:] = d.xpos.numpy()[:, 1:nb1]
        self.xquat[:] = d.xquat.numpy()[:, 1:nb1]
        self.cvel[:] = d.cvel.numpy()[:, 1:nb1]
        self.sim_time[:] = d.time.numpy()
        finite = np.isfinite(self.qpos).all(axis=1) & np.isfinite(self.qvel).all(axis=1)
        self.unstable |= ~finite
        n = int(d.nacon.numpy()[0])
        if n > len(d.contact.worldid):
            raise AmprlError(f"backend=warp: {n} contacts, more than the {len(d.contact.worldid)} allocated; "
                             "raise env.warp_contacts_per_env")
        self.fallen[:] = False
        if n:
            geom = d.contact.geom.numpy()[:n]
            world = d.contact.worldid.numpy()[:n]
            self.fallen[world[self.fall_pair[geom[:, 0], geom[:, 1]]]] = True

    # ------------------------------------------------------------------------------- the backend's part
    def _simulate(self, ctrl: np.ndarray) -> None:
        self._ctrl[:] = ctrl
        self.d.ctrl.assign(self._ctrl)
        with self.wp.ScopedDevice(self.device):
            for _ in range(self.cfg.sim_substeps):
                self.mjw.step2(self.m, self.d)
                self.mjw.step1(self.m, self.d)
        self._read_device()

    def _reset_envs(self, ids: np.ndarray) -> None:
        super()._reset_envs(ids)  # on the host MjData (reference state, task objects), then Φ and buffers
        self._upload(ids)

    def set_state(self, env_id: int, qpos: np.ndarray, qvel: np.ndarray) -> None:
        super().set_state(env_id, qpos, qvel)
        self._upload([env_id])

    def state_dict(self) -> dict:
        self._download(self._all_ids)
        return super().state_dict()

    def load_state_dict(self, s: dict) -> None:
        super().load_state_dict(s)
        self._upload(self._all_ids)

    def sync_host(self, ids=None) -> None:
        """Bring the host MjData of ``ids`` (default: all) up to the device state, for code that reads
        ``env.datas`` (rendering, the Gymnasium render)."""
        self._download(self._all_ids if ids is None else ids)
