"""Hold :class:`~amprl.env.device_loop.DeviceLoop` to the host env's numpy functions, step by step, on the
same simulator state: before each step's resets the state is copied off the device and the host scores
it (observation, Φ, task reward, falls); after them, the reset envs' new observations. Used by
``tests/unit/test_warp_device_loop.py`` on Warp's CPU device and by ``bench/gpu.py`` on a GPU (where
the first run of the device loop is also its first correctness check).

Errors are reported as ``max |device − host| / (atol + rtol·|host|)``: 1 or less is within tolerance.
"""

from __future__ import annotations

import numpy as np
import torch

from amprl.tasks.heading import heading_reward

TOLERANCE = {"obs": (2e-4, 1e-4), "phi": (2e-4, 1e-4), "reward": (1e-5, 0.0)}  # (atol, rtol), float32 against float64


def scaled_error(device: np.ndarray, host: np.ndarray, atol: float, rtol: float) -> float:
    if not device.size:
        return 0.0
    return float(np.max(np.abs(device - host) / (atol + rtol * np.abs(host))))


class HostCheck:
    def __init__(self, loop):
        self.loop, self.env, self.host = loop, loop.env, {}
        reset = loop._reset

        def before_reset(done):
            self._score_on_host()
            reset(done)

        loop._reset = before_reset

    def _sync_goals(self) -> None:
        loop, env = self.loop, self.env
        env.reset_motion_id[:] = loop.reset_motion_id.cpu().numpy()
        env.reset_time[:], env.episode_step[:] = loop.reset_time.cpu().numpy(), loop.episode_step.cpu().numpy()
        if env.task.name == "heading":
            env.task.direction[:], env.task.speed[:] = loop.direction.cpu().numpy(), loop.speed.cpu().numpy()

    def _score_on_host(self) -> None:
        env = self.env
        env._read_device()
        self._sync_goals()
        t = env.task
        reward = (heading_reward(t.direction, t.speed, env.com_vel, zero_unless_advancing=True)
                  if t.name == "heading" else np.zeros(env.num_envs))
        self.host = {"obs": env.observe(), "phi": env.amp_features(), "reward": reward, "fallen": env.fallen.copy(),
                     "enabled": env.termination_enabled(), "rows": int(self.loop.pool_next)}

    def step(self, actions: torch.Tensor):
        """:meth:`DeviceLoop.step`, and ``{name: scaled error or mismatch count}`` of this step."""
        out = self.loop.step(actions)
        obs, next_obs, reward, term, trunc, amp_obs, length, _ = (x.cpu().numpy() for x in out)
        h, env = self.host, self.env
        want_term = h["fallen"] & h["enabled"] & (length > env.cfg.termination_grace_steps)
        want_trunc = (length >= env.time_limit) & ~want_term
        done = term | trunc
        err = {k: scaled_error(v, h[k], *TOLERANCE[k])
               for k, v in (("obs", next_obs), ("phi", amp_obs[:, -env.amp_dim:]), ("reward", reward))}
        err["terminated_mismatch"] = int((term != want_term).sum())
        err["truncated_mismatch"] = int((trunc != want_trunc).sum())
        err["reset_rows_mismatch"] = abs(int(self.loop.pool_next) - h["rows"] - int(done.sum()))
        env._read_device()  # the new states of the reset envs, observed by the host
        self._sync_goals()
        err["reset_obs"] = scaled_error(obs[done], env.observe()[done], *TOLERANCE["obs"])
        return out, err


def worst(errors: list[dict]) -> dict:
    """The largest of each error over steps (mismatches summed)."""
    return {k: (sum if k.endswith("mismatch") else max)(e[k] for e in errors) for k in errors[0]}
