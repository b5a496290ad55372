"""Motion tracking (DeepMimic, Peng et al. 2018): the paper's Table 3 "Motion Tracking" baseline on our character.

The policy sees the clip's phase and is paid for following the clip frame by frame, with the imitation reward
as the released code computes it (``DeepMimicCore/scenes/SceneImitate.cpp``, ``CalcRewardImitate``), not as
the 2018 paper prints it::

    r = 0.5 exp(-s_p E_pose) + 0.05 exp(-s_v E_vel) + 0.15 exp(-10 E_end) + 0.2 exp(-5 E_root) + 0.1 exp(-10 E_com)

(the weights 0.5, 0.05, 0.15, 0.2, 0.1 sum to 1), with ``s_p = 2/15 · J`` and ``s_v = 0.1/15 · J`` for a character
of J DeepMimic joints (15 on the humanoid: 2 and 0.1), and

* ``E_pose = w_root θ_root² + Σ_j w_j θ_j²``: θ the angle between the simulated and the reference rotation of
  each joint (the root's in world, the others relative to their parent; a revolute joint's angle difference),
  ``w`` the character file's ``DiffWeight`` normalised to sum 1 over all its joints;
* ``E_vel``: the same weighted sum of squared joint angular-velocity differences (root: world angular velocity;
  a spherical joint: its angular velocity relative to its parent, in its own frame, from the Euler rates);
* ``E_end = Σ_e ‖p_e − p̂_e‖²`` over the end effectors (the character's key bodies), each relative to its own
  root horizontally and to the ground vertically, in its own heading frame;
* ``E_root = ‖x − x̂‖² + 0.1 θ_root² + 0.01 ‖v − v̂‖² + 0.001 ‖ω − ω̂‖²`` (root position, rotation, linear and
  angular velocity, world);
* ``E_com = 0.1 ‖v_com − v̂_com‖²``.

The paper (2018, Eqs. 5-9) prints weights 0.65 / 0.1 / 0.15 / 0.1, scales 2 / 0.1 / 40 / 10 and no root term;
the code above is what produced the Table 3 column. As in the code, the reference's root is moved
horizontally onto the character's at the start of each cycle of a looping clip (``SyncKinCharNewCycle``).
Departures: the clip's end (a clip that does not loop) ends the episode as a *truncation* (the code calls it a
failure; we bootstrap, and eval does not count it as a fall); ``task.track_termination_distance`` optionally
ends an episode whose mean body-origin distance to the reference exceeds it (the code has none).
The goal observation is the phase in [0, 1), one number, as ``CtController`` gives it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from amprl import rotations as rot
from amprl.errors import ConfigError
from amprl.tasks.base import Task

WEIGHTS = {"pose": 0.5, "vel": 0.05, "end": 0.15, "root": 0.2, "com": 0.1}  # CalcRewardImitate, sum 1
SCALE_END, SCALE_ROOT, SCALE_COM = 10.0, 5.0, 10.0


class TrackState(NamedTuple):
    """What the imitation reward compares, for a batch ``[N]`` of characters (world frame, ground at z = 0)."""

    root_pos: np.ndarray  # [N, 3]
    root_quat: np.ndarray  # [N, 4]
    root_vel: np.ndarray  # [N, 3]
    root_ang_vel: np.ndarray  # [N, 3] world
    sph_rot: np.ndarray  # [N, S, 3, 3] spherical joints' rotations relative to the parent
    sph_vel: np.ndarray  # [N, S, 3] their angular velocities relative to the parent, child frame
    hinge_pos: np.ndarray  # [N, H]
    hinge_vel: np.ndarray  # [N, H]
    key_pos: np.ndarray  # [N, K, 3] end effectors, world
    com_vel: np.ndarray  # [N, 3]


def euler_xyz_body_rates(angles: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """Angular velocity in the child frame of ``R = Rx(a) Ry(b) Rz(c)`` (three hinges x, y, z) from the angles
    ``[..., 3]`` and their rates: ``ω = Rzᵀ Ryᵀ ȧ e_x + Rzᵀ ḃ e_y + ċ e_z``."""
    ex, ey, ez = np.eye(3)
    ry = rot.axis_angle_to_matrix(ey, angles[..., 1])
    rz = rot.axis_angle_to_matrix(ez, angles[..., 2])
    rzt = np.swapaxes(rz, -1, -2)
    wx = np.einsum("...ij,...j->...i", rzt @ np.swapaxes(ry, -1, -2), np.broadcast_to(ex, angles.shape))
    wy = np.einsum("...ij,...j->...i", rzt, np.broadcast_to(ey, angles.shape))
    return wx * rates[..., 0:1] + wy * rates[..., 1:2] + ez * rates[..., 2:3]


def track_state(character, qpos: np.ndarray, qvel: np.ndarray, key_pos: np.ndarray, com_vel: np.ndarray) -> TrackState:
    """From MuJoCo-convention qpos / qvel (root angular velocity in the root frame), world key-body positions
    and centre-of-mass velocities."""
    c = character
    quat = rot.normalize(qpos[:, 3:7])
    dof, dvel = qpos[:, 7 : 7 + c.num_dof], qvel[:, 6 : 6 + c.num_dof]
    sph, sph_rate = dof[:, c.spherical_dofs], dvel[:, c.spherical_dofs]
    return TrackState(qpos[:, 0:3], quat, qvel[:, 0:3], rot.rotate(quat, qvel[:, 3:6]), rot.euler_xyz_to_matrix(sph),
                      euler_xyz_body_rates(sph, sph_rate), dof[:, c.hinge_dofs], dvel[:, c.hinge_dofs], key_pos,
                      com_vel)


def _angle(ra: np.ndarray, rb: np.ndarray) -> np.ndarray:
    """Angle of the rotation between rotation matrices ``[..., 3, 3]``."""
    tr = np.einsum("...ij,...ij->...", ra, rb)  # trace(raᵀ rb)
    return np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))


def _heading_relative(s: TrackState) -> np.ndarray:
    """End effectors relative to the root horizontally and to the ground vertically, in the heading frame."""
    rel = s.key_pos - s.root_pos[:, None, :]
    rel[..., 2] = s.key_pos[..., 2]  # height above the ground (a flat floor at z = 0)
    c, h = rot.heading_cos_sin(s.root_quat)  # (the heading frame the observations and eval use)
    return rot.unyaw(c[:, None], h[:, None], rel)


def imitation_terms(sim: TrackState, ref: TrackState, weights: "JointWeights") -> dict[str, np.ndarray]:
    """The five errors of ``CalcRewardImitate`` per character (see the module docstring)."""
    root_theta2 = _angle(rot.to_matrix(sim.root_quat), rot.to_matrix(ref.root_quat)) ** 2
    pose = (weights.root * root_theta2 + (_angle(sim.sph_rot, ref.sph_rot) ** 2) @ weights.spherical
            + ((sim.hinge_pos - ref.hinge_pos) ** 2) @ weights.hinge)
    vel = (weights.root * np.sum((sim.root_ang_vel - ref.root_ang_vel) ** 2, axis=-1)
           + np.sum((sim.sph_vel - ref.sph_vel) ** 2, axis=-1) @ weights.spherical
           + ((sim.hinge_vel - ref.hinge_vel) ** 2) @ weights.hinge)
    end = np.sum((_heading_relative(sim) - _heading_relative(ref)) ** 2, axis=(-1, -2))
    root = (np.sum((sim.root_pos - ref.root_pos) ** 2, axis=-1) + 0.1 * root_theta2
            + 0.01 * np.sum((sim.root_vel - ref.root_vel) ** 2, axis=-1)
            + 0.001 * np.sum((sim.root_ang_vel - ref.root_ang_vel) ** 2, axis=-1))
    com = 0.1 * np.sum((sim.com_vel - ref.com_vel) ** 2, axis=-1)
    return {"pose": pose, "vel": vel, "end": end, "root": root, "com": com}


def imitation_reward(sim: TrackState, ref: TrackState, weights: "JointWeights") -> np.ndarray:
    """DeepMimic's imitation reward in [0, 1] per character; 1 where the character is the reference."""
    e = imitation_terms(sim, ref, weights)
    scales = {"pose": 2.0 / 15 * weights.num_joints, "vel": 0.1 / 15 * weights.num_joints, "end": SCALE_END,
              "root": SCALE_ROOT, "com": SCALE_COM}
    return sum(WEIGHTS[k] * np.exp(-scales[k] * e[k]) for k in WEIGHTS)


class JointWeights(NamedTuple):
    """A character's ``DiffWeight`` per joint, normalised to sum 1 over all its DeepMimic joints."""

    root: float
    spherical: np.ndarray  # [S], in the order of Character.spherical_dofs
    hinge: np.ndarray  # [H], in the order of Character.hinge_dofs
    num_joints: int  # DeepMimic's joint count (root and fixed joints included)

    @classmethod
    def of(cls, character) -> "JointWeights":
        table = dict(character.spec.joint_weights)
        if not table:
            raise ConfigError(f"character '{character.spec.name}' has no tracking joint weights (a mapping written "
                              "before they were added: run amprl characters convert again)")
        groups = {g.dofs: g.name for g in character.joints}
        missing = [g.name for g in character.joints if g.name not in table]
        if missing or "root" not in table:
            raise ConfigError(f"character '{character.spec.name}': no tracking weight for {', '.join(missing or ['root'])}")
        total = sum(table.values())
        sph = np.array([table[groups[tuple(d)]] for d in character.spherical_dofs.tolist()]) / total
        hin = np.array([table[groups[(int(d),)]] for d in character.hinge_dofs]) / total
        return cls(table["root"] / total, sph.reshape(-1), hin.reshape(-1), len(table))


class TrackTask(Task):
    name = "track"
    goal_dim = 1  # the phase
    task_reward_weight = 1.0  # tracking alone: no style reward (w_S = 0)

    def bind(self, env):
        if env.cfg.default_pose_prob > 0:
            raise ConfigError("task track follows the clip each episode starts from: set env.default_pose_prob=0")
        self.weights = JointWeights.of(env.character)
        n = env.num_envs
        self.ref_offset = np.zeros((n, 3))  # horizontal shift of the reference root (re-synced every cycle)
        self.cycle = np.zeros(n, dtype=np.int64)
        self._lengths = env.motion_lib.lengths
        self._wrap = np.array([m.loop == "wrap" for m in env.motion_lib.motions])
        self._com_table = self._com_vel_table(env)
        self._ref_now: tuple | None = None

    def _clip_time(self, env) -> tuple[np.ndarray, np.ndarray]:
        mid = np.maximum(env.reset_motion_id, 0)
        return mid, env.reset_time + env.episode_step * env.dt

    def reset(self, env, ids):
        self.ref_offset[ids] = 0.0  # (called before the env zeroes episode_step: the clip time is the reset time)
        mid = np.maximum(env.reset_motion_id[ids], 0)
        self.cycle[ids] = np.floor(env.reset_time[ids] / self._lengths[mid]).astype(np.int64)

    def phase(self, env) -> np.ndarray:
        mid, t = self._clip_time(env)
        frac = t / self._lengths[mid]
        return np.where(self._wrap[mid], frac - np.floor(frac), np.minimum(frac, 1.0))

    def goal_obs(self, env):
        return self.phase(env)[:, None]

    def _com_vel_table(self, env) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per clip: its frame times and the reference centre-of-mass velocity there (central differences of the
        CoM of its frames), interpolated at run time instead of two more forward kinematics per step."""
        c, out = env.character, []
        masses, ipos = c.model.body_mass[1:], c.model.body_ipos[1:]
        for m in env.motion_lib.motions:
            xpos, xmat = c.forward_kinematics(m.qpos[:, 0:3], m.qpos[:, 3:7], m.qpos[:, 7 : 7 + c.num_dof])
            xipos = xpos[:, 1:] + np.einsum("nbij,bj->nbi", xmat[:, 1:], ipos)
            com = np.einsum("nbi,b->ni", xipos, masses) / masses.sum()
            out.append((m.times, np.gradient(com, m.times, axis=0)))
        return out

    def _ref_com_vel(self, mid: np.ndarray, t: np.ndarray) -> np.ndarray:
        v = np.empty((len(t), 3))
        for i in np.unique(mid):
            sel = mid == i
            times, vel = self._com_table[i]
            tt = np.mod(t[sel], times[-1]) if self._wrap[i] else np.clip(t[sel], 0.0, times[-1])
            v[sel] = np.stack([np.interp(tt, times, vel[:, k]) for k in range(3)], axis=1)
        return v

    def post_step(self, env):
        mid, t = self._clip_time(env)
        qpos, qvel = env.motion_lib.qpos_qvel(mid, t)
        c = env.character
        xpos, _ = c.forward_kinematics(qpos[:, 0:3], qpos[:, 3:7], qpos[:, 7 : 7 + c.num_dof])
        xpos = xpos[:, 1:]
        com_vel = self._ref_com_vel(mid, t)
        cycle = np.floor(t / self._lengths[mid]).astype(np.int64)
        new = self._wrap[mid] & (cycle > self.cycle)  # SyncKinCharNewCycle: the reference root onto the character's
        self.ref_offset[new, :2] = env.qpos[new, :2] - qpos[new, :2]
        self.cycle = cycle
        qpos[:, 0:3] += self.ref_offset
        xpos = xpos + self.ref_offset[:, None, :]
        self._ref_now = (qpos, qvel, xpos, com_vel)

    def _ref_state(self, env) -> tuple[TrackState, np.ndarray]:
        if self._ref_now is None:
            self.post_step(env)
        qpos, qvel, xpos, com_vel = self._ref_now
        return track_state(env.character, qpos, qvel, xpos[:, env.character.key_body_ids - 1], com_vel), xpos

    def reward(self, env):
        ref, _ = self._ref_state(env)
        sim = track_state(env.character, env.qpos, env.qvel, env.xpos[:, env.character.key_body_ids - 1], env.com_vel)
        return imitation_reward(sim, ref, self.weights)

    def truncated(self, env) -> np.ndarray:
        """A clip that does not loop has ended."""
        mid, t = self._clip_time(env)
        return ~self._wrap[mid] & (t >= self._lengths[mid] - 1e-9)

    def terminated(self, env) -> np.ndarray | None:
        limit = self.cfg.track_termination_distance
        if limit is None:
            return None
        _, xpos = self._ref_state(env)
        return np.linalg.norm(env.xpos - xpos, axis=-1).mean(axis=-1) > limit
