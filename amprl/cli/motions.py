"""``amprl motions ...``: look at, convert, fetch and render motion clips."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from amprl.cli.outputs import FORCE_HELP, check_output_file
from amprl.errors import AmprlError

app = typer.Typer(help="Inspect, convert, download and render motion clips.", no_args_is_help=True)


CHARACTER_HELP = ("The character: humanoid (amprl's), deepmimic:dog3d (the paper's dog, fetched and converted on "
                  "first use), or the path of an MJCF written by amprl characters convert (its mapping file beside it "
                  "says the clips' frame layout).")


def inspect_report(spec: str, character: str = "humanoid") -> dict:
    """The numbers ``inspect`` prints for one clip (the keys of ``--json``)."""
    from amprl.character import load_character
    from amprl.motion import quality
    from amprl.motion.sources import load_spec

    c = load_character(character)
    m = load_spec(spec, c)
    return {
        "frames": m.num_frames,
        "fps": round(m.fps, 4),
        "duration_s": round(m.length, 6),
        "loop": m.loop,
        "joint_limit_violations_deg": quality.joint_limit_violations_deg(c, m),
        "min_foot_height_m": round(quality.min_foot_height(c, m), 6),
        "max_floor_penetration_m": (depth := quality.floor_penetration(c, m))[0],
        "deepest_body": depth[1],
        "foot_contact_fraction": quality.foot_contacts(c, m),
        "max_replay_feature_error": quality.replay_feature_error(c, m),
    }


def _per_clip(files: list[str], report, as_json: bool) -> tuple[list[tuple[str, dict]], int]:
    """``report(spec)`` for every clip the arguments name: printed as one JSON line each with ``--json``, else
    kept for the table; a clip that fails is one ``error:`` line (the others still reported). (rows, failures)."""
    from amprl.motion.sources import expand_specs

    rows, failed = [], 0
    for spec in expand_specs(files):
        try:
            rep = report(spec)
        except AmprlError as e:
            failed += 1
            print(f"error: {e}", file=sys.stderr, flush=True)
            continue
        if as_json:
            print(json.dumps(rep), flush=True)
        else:
            rows.append((spec, rep))
    return rows, failed


@app.command()
def inspect(
    files: list[str] = typer.Argument(..., help="Motion files, folders, or names (builtin:walk, deepmimic:walk)."),
    as_json: bool = typer.Option(False, "--json", help="One JSON object per file, one per line, in argument order."),
    character: str = typer.Option("humanoid", "--character", help=CHARACTER_HELP),
):
    """Frames, fps, duration, loop mode, joint-limit violations, lowest foot, floor penetration, each foot's share of
    frames on the ground, and Φ replay parity."""
    rows, failed = _per_clip(files, lambda spec: inspect_report(spec, character), as_json)
    if rows:
        t = Table(title="motion clips")
        for col in ("file", "frames", "fps", "duration (s)", "loop", "worst limit violation", "min foot (m)",
                    "deepest in floor", "feet on ground", "replay Φ error"):
            t.add_column(col)
        for spec, r in rows:
            v = r["joint_limit_violations_deg"]
            worst = max(v.items(), key=lambda kv: kv[1]) if v else None
            t.add_row(
                Path(spec).name if Path(spec).exists() else spec, str(r["frames"]), f"{r['fps']:.2f}", f"{r['duration_s']:.3f}",
                r["loop"], f"{worst[0]} {worst[1]:.1f}°" if worst else "none", f"{r['min_foot_height_m']:+.4f}",
                f"{r['max_floor_penetration_m'] * 100:.1f} cm ({r['deepest_body']})",
                " ".join(f"{k} {v:.0%}" for k, v in r["foot_contact_fraction"].items()),
                f"{r['max_replay_feature_error']:.2e}",
            )
        Console().print(t)
    if failed:
        raise typer.Exit(2)  # input mistakes (one line each above); the good files were still reported


@app.command()
def playback(
    files: list[str] = typer.Argument(..., help="Motion files, folders, or names (builtin:walk, deepmimic:walk)."),
    as_json: bool = typer.Option(False, "--json", help="One JSON object per file, one per line, in argument order."),
    character: str = typer.Option("humanoid", "--character", help=CHARACTER_HELP),
    lead_iterations: int = typer.Option(20, "--lead-iterations", min=0, help="Tries per control step at the "
                                        "target that reaches the clip's pose (0: the pose itself as the PD target)."),
    gain_scale: float = typer.Option(1.0, "--gain-scale", min=0.0, help="Multiply the PD gains (kp, kd) by this."),
):
    """Can the body perform the clip? Its root driven along the clip, its joints by the PD actuators: the pose
    error left (m), and per joint the angle error, torque saturation and the clip's excess over the range."""
    from amprl.character import load_character
    from amprl.motion.playback import pd_playback
    from amprl.motion.sources import load_spec

    if gain_scale <= 0:
        raise AmprlError(f"--gain-scale must be positive, got {gain_scale}")
    c = load_character(character)

    def report(spec: str) -> dict:
        m = load_spec(spec, c)
        following = pd_playback(c, m, gain_scale=gain_scale)
        rep = pd_playback(c, m, gain_scale=gain_scale, lead_iterations=lead_iterations)
        return {"file": spec, **rep, "pose_error_following_pose_m": following["pose_error_m"]}

    rows, failed = _per_clip(files, report, as_json)
    if rows:
        t = Table(title=f"PD playback, root on the clip ({lead_iterations} tries per step at the reaching target)")
        for col in ("file", "error, pose as target (m)", "error, reaching target (m)",
                    "worst joints (RMS error, share torque-saturated, clip beyond range)"):
            t.add_column(col)
        for spec, r in rows:
            worst = sorted(r["joints"].items(), key=lambda kv: -kv[1]["rms_error_deg"])[:3]
            t.add_row(Path(spec).name if Path(spec).exists() else spec, f"{r['pose_error_following_pose_m']:.4f}",
                      f"{r['pose_error_m']:.4f}", "; ".join(
                          f"{k} {v['rms_error_deg']:.1f}° {v['torque_saturation']:.0%} {v['target_clipped_deg']:.0f}°"
                          for k, v in worst))
        Console().print(t)
    if failed:
        raise typer.Exit(2)


@app.command()
def convert(
    src: str = typer.Argument(..., help="Input clip: any supported format (.txt/.json DeepMimic, .npy poselib, .npz) or a name."),
    dst: Path = typer.Argument(..., help="Output .npz path (amprl motion format v1)."),
    fps: float = typer.Option(0.0, help="Resample to this uniform frame rate first (0 = keep the source frames)."),
):
    """Convert a clip to our .npz format (plain arrays, no pickle)."""
    from amprl.character import load_character
    from amprl.motion.io import save_npz
    from amprl.motion.sources import load_spec

    c = load_character()
    m = load_spec(src, c)
    if fps < 0:
        raise AmprlError(f"--fps must be >= 0, got {fps}")
    if fps > 0:
        m = m.resampled(fps)
    out = save_npz(m, dst, c)
    print(f"wrote {out} ({m.num_frames} frames, {m.length:.3f} s, loop={m.loop})")


@app.command()
def download(
    source: str = typer.Argument(..., help="Where from: 'deepmimic' (xbpeng/DeepMimic at a pinned commit)."),
    clips: str = typer.Option("", help="Comma-separated clip names (default: all: walk,run,jog,spinkick,backflip,"
                              "roll and the dog's dog3d_trot,dog3d_pace,dog3d_canter,dog3d_spin)."),
):
    """Fetch clips, verify their pinned sha256, keep them in $AMPRL_CACHE (default ~/.cache/amprl).

    A dog clip brings the dog's character and controller files (character.name=deepmimic:dog3d). A clip named
    to train, inspect or render is fetched then if it is not cached. $AMPRL_MIRROR overrides the upstream base
    URL (the folder holding motions/, characters/ and controllers/)."""
    from amprl.download import SOURCES, download_deepmimic

    if source not in SOURCES:
        raise AmprlError(f"unknown source '{source}'; known: {', '.join(SOURCES)}")
    names = [c.strip() for c in clips.split(",") if c.strip()] or None
    paths = download_deepmimic(names)
    print(f"{len(paths)} clip(s) in {paths[0].parent}")


@app.command()
def render(
    file: str = typer.Argument(..., help="Clip to play (file or name)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output video (.mp4)."),
    fps: float = typer.Option(30.0, help="Video frame rate."),
    width: int = typer.Option(640, help="Video width in pixels."),
    height: int = typer.Option(360, help="Video height in pixels."),
    cycles: int = typer.Option(2, help="How many times to play a looping clip."),
    still: Path = typer.Option(None, help="Also save the middle frame as a PNG here."),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
    character: str = typer.Option("humanoid", "--character", help=CHARACTER_HELP),
):
    """Kinematic playback video with MuJoCo's offscreen renderer (MUJOCO_GL=egl by default)."""
    from amprl.character import load_character

    check_output_file(out, "-o", (".mp4",), force)
    if still is not None:
        check_output_file(still, "--still", (".png",), force)
    for name, v in (("--width", width), ("--height", height)):
        if v < 1:
            raise AmprlError(f"{name} must be >= 1, got {v}")
    if fps <= 0:
        raise AmprlError(f"--fps must be > 0, got {fps}")
    from amprl.motion.sources import load_spec
    from amprl.render import render_motion

    c = load_character(character)
    m = load_spec(file, c)
    path = render_motion(c, m, out, fps=fps, width=width, height=height, cycles=max(1, cycles), still=still)
    print(f"wrote {path}" + (f" and {still}" if still else ""), file=sys.stdout)
