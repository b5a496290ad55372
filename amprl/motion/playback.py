"""Can the character's body perform a clip? PD playback with the root driven along the clip.

The character starts in the clip's first frame. At every physics step its root (the free joint) is set to the
clip's root pose and velocity at that instant, and its hinges follow the clip through the character's own PD
actuators: the target of each control step is the clip's joint angles at the end of that step, clipped to the
actuator's range, exactly what a policy's action becomes. No policy, no balance to keep: what remains between
the body and the clip is what the MJCF (joint ranges, masses, contacts), the PD gains and the torque limits
cannot do, and what the retarget asks beyond the joint ranges.

It separates the three suspects when a policy tracks a clip badly: a small playback error says the body can
perform the clip and the shortfall is the policy's (balance, learning); a large one, with the joints and the
torque saturation it names, says the body cannot. (``amprl motions playback``; docs/clips.md.)
"""

from __future__ import annotations

import mujoco
import numpy as np

from amprl.character import Character
from amprl.motion.motion import Motion


def pd_playback(character: Character, motion: Motion, control_hz: float = 30.0, seconds: float | None = None,
                gain_scale: float = 1.0, lead_iterations: int = 0, start: float = 0.0, record: bool = False) -> dict:
    """Play ``motion`` (for its length, or ``seconds`` of a looping clip) on ``character`` as above; returns

    * ``pose_error_m``: Eq. 10's mean body-position error against the clip, root-relative, on the same clock (no
      time warping: the root is the clip's), mean over control steps, and ``pose_error_max_m`` its worst step;
    * ``joints``: per joint (a spherical joint's three hinges together) its ``rms_error_deg``, its
      ``torque_saturation`` (the share of physics steps with an actuator at its torque limit) and its
      ``target_clipped_deg`` (the largest amount the clip's angle lies outside the actuator's range);
    * with ``record``: ``qpos``/``qvel`` ``[T+1, nq/nv]``, the simulated state at ``start`` and after each control
      step, and ``times`` the clip times they are at.

    ``gain_scale`` multiplies the PD gains (kp and kd), to see how the answer depends on them.
    ``lead_iterations`` > 0: each control step's target is not the clip's pose but the one that reaches it —
    the step is simulated again from its start with the target moved by what the last try missed, this many
    times (within the actuator's range) — the best a policy's action could do at that step, which a PD
    controller following the pose itself (0) lags by about kd/kp seconds. ``start``: the clip time to begin at."""
    if seconds is not None and seconds <= 0:
        raise ValueError(f"seconds must be positive, got {seconds}")
    m = character.model if gain_scale == 1.0 else _scaled_gains(character.model, gain_scale)
    d = mujoco.MjData(m)
    sub = round(1.0 / (control_hz * m.opt.timestep))
    steps = max(1, int(np.floor((seconds or motion.length) / (sub * m.opt.timestep) + 1e-9)))
    act_dof = character.actuator_dof
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    times = start + np.arange(steps * sub + 1) * m.opt.timestep  # every physics step's instant
    ref_q, ref_v = motion.qpos_qvel_at(times)
    ref_x, _ = character.forward_kinematics(ref_q[::sub, :3], ref_q[::sub, 3:7], ref_q[::sub, 7:])
    want = ref_x[1:, 1:] - ref_x[1:, 1:2]  # [T, B, 3], root-relative, at the end of each control step
    d.qpos[:], d.qvel[:] = ref_q[0], ref_v[0]
    mujoco.mj_forward(m, d)
    states = [(d.qpos.copy(), d.qvel.copy())]
    body_err, ang_err = [], []
    saturated, clipped = np.zeros(m.nu), np.zeros(m.nu)
    for k in range(steps):
        want_q = ref_q[(k + 1) * sub, 7:][act_dof]
        clipped = np.maximum(clipped, np.maximum(lo - want_q, 0) + np.maximum(want_q - hi, 0))
        saturated += _reach(m, d, want_q, ref_q, ref_v, range(k * sub, (k + 1) * sub), lead_iterations, act_dof)
        d.qpos[:7], d.qvel[:6] = ref_q[(k + 1) * sub, :7], ref_v[(k + 1) * sub, :6]
        mujoco.mj_kinematics(m, d)
        if record:
            states.append((d.qpos.copy(), d.qvel.copy()))
        got = d.xpos[1:] - d.xpos[1]
        body_err.append(float(np.linalg.norm(got - want[k], axis=-1).mean()))
        ang_err.append((d.qpos[7:] - ref_q[(k + 1) * sub, 7:] + np.pi) % (2 * np.pi) - np.pi)  # (wrapped)
    joints = _joint_report(character, np.degrees(np.array(ang_err)), saturated / (steps * sub), clipped)
    out = {
        "pose_error_m": float(np.mean(body_err)),
        "pose_error_max_m": float(np.max(body_err)),
        "control_steps": steps,
        "gain_scale": gain_scale,
        "lead_iterations": lead_iterations,
        "joints": joints,
    }
    if record:
        out.update(qpos=np.array([q for q, _ in states]), qvel=np.array([v for _, v in states]),
                   times=times[::sub])
    return out


def _scaled_gains(model: mujoco.MjModel, scale: float) -> mujoco.MjModel:
    """A copy of ``model`` with every position actuator's kp and kd times ``scale``."""
    m = model.__copy__()
    m.actuator_gainprm[:, 0] *= scale
    m.actuator_biasprm[:, 1] *= scale
    m.actuator_biasprm[:, 2] *= scale
    return m


def _snapshot(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    state = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    return state


def _restore(m: mujoco.MjModel, d: mujoco.MjData, state: np.ndarray) -> None:
    mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(m, d)


def _reach(m, d, want_q, ref_q, ref_v, physics_steps, lead_iterations: int, act_dof) -> np.ndarray:
    """One control step, the root riding the clip: the PD target ``want_q`` (clipped into the actuators' range),
    then ``lead_iterations`` times the step again from its start with the target moved by what it missed. Returns
    per actuator the number of physics steps at its torque limit (of the last try)."""
    lo, hi, limit = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1], m.actuator_forcerange[:, 1]
    target, snap, d_end = np.clip(want_q, lo, hi), _snapshot(m, d), want_q
    for it in range(lead_iterations + 1):
        if it:  # (this step again from its start, the target moved by what it missed)
            _restore(m, d, snap)
            target = np.clip(target + (want_q - d_end), lo, hi)
        d.ctrl[:] = target
        sat = np.zeros(m.nu)
        for i in physics_steps:
            d.qpos[:7], d.qvel[:6] = ref_q[i, :7], ref_v[i, :6]
            mujoco.mj_step(m, d)
            sat += np.abs(d.actuator_force) >= 0.999 * limit
        d_end = d.qpos[7:][act_dof]
    return sat


def _joint_report(character: Character, ang_deg: np.ndarray, saturated: np.ndarray, clipped: np.ndarray) -> dict:
    """Per joint group: RMS angle error over the steps ``ang_deg [T, DoF]``, the largest share of physics steps
    one of its actuators spent at its torque limit, and how far the clip's angle went outside the range."""
    by_act = {int(dof): a for a, dof in enumerate(character.actuator_dof)}
    joints = {}
    for g in character.joints:
        acts = [by_act[i] for i in g.dofs]
        joints[g.name] = {
            "rms_error_deg": round(float(np.sqrt((ang_deg[:, list(g.dofs)] ** 2).sum(axis=1).mean())), 3),
            "torque_saturation": round(float(saturated[acts].max()), 4),
            "target_clipped_deg": round(float(np.degrees(clipped[acts].max())), 3),
        }
    return joints
