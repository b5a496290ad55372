"""``amprl characters``: a DeepMimic character file as a MuJoCo model."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from amprl.errors import AmprlError

app = typer.Typer(help="Characters: convert a DeepMimic character file into an MJCF and its motion mapping.",
                  no_args_is_help=True)


@app.command("convert")
def convert_cmd(
    character: Path = typer.Argument(..., help="DeepMimic character file (JSON: Skeleton.Joints, BodyDefs)."),
    controller: Path = typer.Option(None, "--controller", help="Its PD controller file (PDControllers: Kp, Kd per "
                                    "joint); without it every actuator has kp = kv = 0."),
    out: Path = typer.Option(..., "--out", "-o", help="The MJCF to write; the mapping goes beside it as "
                             "<stem>.mapping.json."),
    check: list[Path] = typer.Option(None, "--check", help="DeepMimic motion files of this character: report each "
                                     "one's largest forward-kinematics difference between the MJCF and the "
                                     "character file's own tree (repeatable)."),
    force: bool = typer.Option(False, "--force", help="Overwrite existing files."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
):
    """Convert a DeepMimic character (and its PD controller) into an MJCF with the mapping the motion loader needs."""
    import mujoco
    import numpy as np

    from amprl.character.deepmimic_file import load_character_file
    from amprl.character.deepmimic_mjcf import fk_errors, mapping, to_mjcf, write_character

    char = load_character_file(character, controller)
    side = out.with_name(out.stem + ".mapping.json")
    for p in (out, side):
        if p.exists() and not force:
            raise AmprlError(f"{p} exists; pass --force to overwrite it")
    model = mujoco.MjModel.from_xml_string(to_mjcf(char, out.stem))
    report = {"mjcf": str(out), "mapping": str(side), "bodies": model.nbody - 1, "dofs": model.nv - 6,
              "actuators": model.nu, "mass_kg": float(model.body_mass.sum()), "frame_size": char.frame_size,
              "end_effectors": mapping(char)["end_effectors"], "fk_error_mm": {}}
    for clip in check or []:
        try:
            frames = np.asarray(json.loads(Path(clip).read_text())["Frames"], dtype=float)
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise AmprlError(f"{clip}: not a DeepMimic motion file ({type(e).__name__}: {e})") from None
        if frames.ndim != 2 or frames.shape[1] != char.frame_size:
            raise AmprlError(f"{clip}: its frames have {frames.shape[-1]} numbers; {character} needs "
                             f"{char.frame_size} (a clip of another character?)")
        report["fk_error_mm"][Path(clip).name] = float(fk_errors(char, model, frames).max() * 1000)
    write_character(char, out)
    if as_json:
        print(json.dumps(report))
        return
    print(f"wrote {out} ({report['bodies']} bodies, {report['dofs']} DoF, {report['actuators']} actuators, "
          f"{report['mass_kg']:.2f} kg) and {side} (frames of {char.frame_size} numbers)")
    for clip, err in report["fk_error_mm"].items():
        print(f"  {clip}: largest forward-kinematics difference {err:.2e} mm")
