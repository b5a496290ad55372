"""Offscreen rendering with MuJoCo's renderer: kinematic playback of a clip to MP4 (and PNG stills).

Needs an OpenGL backend without a screen: ``MUJOCO_GL=egl`` (Debian: ``libegl1 libgl1-mesa-dri``;
software rendering works on CPU) or ``osmesa``. The CLI sets ``MUJOCO_GL=egl`` unless it is set.
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import imageio.v2 as imageio  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from amprl.character import Character  # noqa: E402
from amprl.errors import AmprlError  # noqa: E402
from amprl.motion.motion import Motion  # noqa: E402


class Camera:
    """A camera that follows the root from the side (the character walks along +x)."""

    def __init__(self, distance: float = 3.5, elevation: float = -12.0, azimuth: float = 90.0):
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.distance, self.cam.elevation, self.cam.azimuth = distance, elevation, azimuth
        self.base_distance = distance

    def follow(self, root_pos: np.ndarray, focus: np.ndarray | None = None) -> mujoco.MjvCamera:
        """Look at the root; with ``focus`` (a task's goal), at the middle of the two, far enough for both."""
        if focus is None:
            self.cam.lookat[:] = [root_pos[0], root_pos[1], 0.9]
            return self.cam
        mid = 0.5 * (np.asarray(root_pos[:2]) + np.asarray(focus[:2]))
        self.cam.lookat[:] = [mid[0], mid[1], 0.7]
        self.cam.distance = max(self.base_distance, 1.3 * float(np.linalg.norm(np.asarray(focus[:2]) - root_pos[:2])))
        return self.cam


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # no GL backend
        raise AmprlError(
            f"could not create an offscreen OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {e}. "
            "Install libegl1 and libgl1-mesa-dri (Debian) and use MUJOCO_GL=egl"
        ) from None


def render_motion(
    character: Character,
    motion: Motion,
    out: str | Path,
    *,
    fps: float = 30.0,
    width: int = 640,
    height: int = 360,
    cycles: int = 1,
    still: str | Path | None = None,
) -> Path:
    """Play ``motion`` kinematically (``mj_forward`` per frame) into an MP4 at ``out``.

    ``cycles`` plays a ``wrap`` clip that many times; ``still`` also saves the middle frame as PNG."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    duration = motion.length * (cycles if motion.loop == "wrap" else 1)
    times = np.arange(0.0, duration + 1e-9, 1.0 / fps)
    qpos, _ = motion.qpos_qvel_at(times)
    model = character.model
    data = mujoco.MjData(model)
    renderer = make_renderer(model, width, height)
    camera = Camera()
    mid = len(times) // 2
    try:
        with imageio.get_writer(out, fps=fps, codec="libx264", quality=7, macro_block_size=8) as writer:
            for i, q in enumerate(qpos):
                data.qpos[:] = q
                mujoco.mj_forward(model, data)
                renderer.update_scene(data, camera=camera.follow(q[:3]))
                frame = renderer.render()
                writer.append_data(frame)
                if still is not None and i == mid:
                    Path(still).parent.mkdir(parents=True, exist_ok=True)
                    imageio.imwrite(still, frame)
    finally:
        renderer.close()
    return out


def ghost_model(env):
    """The env's scene plus a translucent, non-colliding copy of the character (prefix ``ghost_``)."""
    spec = mujoco.MjSpec.from_file(str(env.character.xml_path))
    env.task.build(spec)
    ghost = mujoco.MjSpec.from_file(str(env.character.xml_path))
    for g in ghost.geoms:
        g.rgba = [0.95, 0.75, 0.3, 0.35]
        g.contype, g.conaffinity = 0, 0
    root = env.character.body_names[0]  # (the free joint's body: pelvis for the humanoid)
    spec.worldbody.add_frame().attach_body(ghost.body(root), "ghost_", "")
    model = spec.compile()
    return model, int(model.joint("ghost_root").qposadr[0])


def draw_markers(scene: mujoco.MjvScene, markers) -> None:
    """Add the task's :class:`~amprl.tasks.base.Marker` geoms to a scene already updated for this frame."""
    for m in markers:
        if scene.ngeom >= scene.maxgeom:
            return
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], m.type, np.asarray(m.size, float), np.asarray(m.pos, float),
                            np.asarray(m.mat, float).reshape(9), np.asarray(m.rgba, np.float32))
        scene.ngeom += 1
