"""``amprl render``: a trained run's policy filmed beside its reference clip (the drawing is :mod:`amprl.render`'s)."""

from __future__ import annotations

from pathlib import Path

from amprl.render import Camera, draw_markers, ghost_model, make_renderer  # (first: it sets MUJOCO_GL)

import imageio.v2 as imageio  # noqa: E402
import mujoco  # noqa: E402


def render_run(run_dir, out, *, steps: int = 300, ghost: bool | None = None, width: int = 640, height: int = 360,
               seed: int = 0, ghost_offset: float = 1.0, still: str | Path | None = None,
               still_step: int | None = None) -> Path:
    """Play the run's policy (deterministic) from a reference start and film it with a tracking camera.

    For style-only runs the reference clip, played from the same start time, walks beside it as a
    translucent ghost (``ghost_offset`` m to its left); ``ghost`` forces it on or off. The task's goal
    is drawn where the scene has no object for it (heading: an arrow along d*, its length ∝ v*;
    location: a disc at x*). ``still``: also save the frame of ``still_step`` (default: the middle) as PNG."""
    from amprl.algo.rollout import policy_actor, run_policy
    from amprl.builder import load_trained_run

    run = load_trained_run(run_dir, num_envs=1, seed=seed)
    cfg, env = run.cfg, run.env
    obs, _ = env.reset(seed=seed)
    show_ghost = (cfg.task.name == "style") if ghost is None else ghost
    mid, t0 = int(env.reset_motion_id[0]), float(env.reset_time[0])
    show_ghost = show_ghost and mid >= 0
    if show_ghost:
        model, gadr = ghost_model(env)
    else:
        model, gadr = env.model, None
    data = mujoco.MjData(model)
    renderer = make_renderer(model, width, height)
    camera = Camera(elevation=-12.0 if cfg.task.name in ("style", "obstacles") else -30.0)  # (goals on the ground show)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    nq = env.model.nq
    try:
        steps_iter = run_policy(env, policy_actor(run.policy, deterministic=True), obs, steps)  # auto-resets
        with imageio.get_writer(out, fps=cfg.env.control_hz, codec="libx264", quality=7, macro_block_size=8) as writer:
            for t in range(steps + 1):
                data.qpos[:nq] = env.datas[0].qpos
                data.mocap_pos[: env.model.nmocap] = env.datas[0].mocap_pos
                if show_ghost:
                    q, _ = env.motion_lib.motions[mid].qpos_qvel_at([t0 + t * env.dt])
                    q = q[0]
                    q[1] += ghost_offset
                    data.qpos[gadr : gadr + env.character.nq] = q
                mujoco.mj_forward(model, data)
                renderer.update_scene(data, camera=camera.follow(env.datas[0].qpos[:3], env.task.focus(env, 0)))
                draw_markers(renderer.scene, env.task.markers(env, 0))
                frame = renderer.render()
                writer.append_data(frame)
                if still is not None and t == (steps // 2 if still_step is None else min(still_step, steps)):
                    Path(still).parent.mkdir(parents=True, exist_ok=True)
                    imageio.imwrite(still, frame)
                if t == steps:
                    break
                next(steps_iter)
    finally:
        renderer.close()
    return out
