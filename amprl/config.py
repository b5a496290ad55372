"""Typed configuration: every default lives here, once.

``Config`` is the whole run; it loads from YAML (``Config.from_yaml``), takes dotted overrides
(``env.num_envs=32``) and is saved resolved into each run folder. Unknown keys are errors.
Sources of defaults: [paper] = AMP paper Table 4 / §6–8, [code] = the authors' released DeepMimic
AMP files, [cpu] = sized for a 2-core CPU box (the GPU anchors use 4096 envs).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from amprl.errors import ConfigError


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class EnvConfig(_Strict):
    num_envs: int = Field(64, ge=1, description="characters simulated together [cpu]")
    control_hz: float = Field(30.0, gt=0, description="policy rate [paper §8.1]")
    sim_substeps: int = Field(8, ge=1, description="physics steps per control step (model timestep 1/240 s)")
    episode_steps: int = Field(300, ge=1, description="time limit in control steps (10 s) → truncation")
    default_pose_prob: float = Field(0.0, ge=0, le=1, description="reset to the standing pose instead of RSI")
    reset_max_dof_vel: float = Field(20.0, gt=0, description="rad/s; reference hinge rates are clamped to this at reset")
    early_termination: bool = Field(True, description="end an episode when a non-foot body touches the ground")
    termination_grace_steps: int = Field(5, ge=0, description="control steps after reset without early termination")
    fall_contact_bodies: list[str] | None = Field(None, description="bodies whose ground contact ends an episode (None: all but the feet)")
    num_amp_obs_steps: int = Field(2, ge=2, description="states per discriminator sample: (s, s') = 2 [paper]")
    action_nan: Literal["reject", "zero"] = Field("reject", description="NaN actions: raise an error, or replace by 0")


class TaskConfig(_Strict):
    name: Literal["style", "heading", "location", "dribble", "strike", "obstacles"] = "style"
    # heading / obstacles
    speed_min: float = Field(1.0, ge=0, description="target speed range, m/s [paper: 1–5]")
    speed_max: float = Field(5.0, ge=0)
    resample_steps_min: int = Field(150, ge=1, description="goal re-sampled after a random number of control steps")
    resample_steps_max: int = Field(300, ge=1)
    # location / dribble / strike
    target_distance_max: float = Field(10.0, gt=0, description="targets within this distance, m [paper]")
    location_speed: float = Field(1.0, ge=0, description="v* minimum speed towards the target, m/s [paper]")
    # strike
    strike_body: str = Field("right_hand", description="end effector that must hit the target")
    hit_radius: float = Field(0.2, gt=0, description="m [code]")
    hit_speed: float = Field(1.5, gt=0, description="m/s towards the target [code]")
    near_distance: float = Field(1.375, gt=0, description="m [paper]; the code uses 1.4")
    # obstacles
    terrain_seed: int = 0
    course_speed: float = Field(2.0, gt=0, description="v* along the course, m/s (not stated in the paper)")
    observe_ceiling: bool = Field(True, description="add 100 overhead-clearance samples to the height map")


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """``["env.num_envs=32", "task.name=heading"]`` applied to a nested dict (values parsed as YAML)."""
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override '{item}' must look like section.key=value")
        key, value = item.split("=", 1)
        parts = key.strip().split(".")
        cur = data
        for p in parts[:-1]:
            cur = cur.setdefault(p, {})
            if not isinstance(cur, dict):
                raise ConfigError(f"override '{item}': '{p}' is not a section")
        cur[parts[-1]] = yaml.safe_load(value)
    return data


def load_model(cls, path: str | Path | None = None, overrides: list[str] | None = None):
    data: dict = {}
    if path is not None:
        p = Path(path)
        try:
            data = yaml.safe_load(p.read_text()) or {}
        except (OSError, yaml.YAMLError) as e:
            raise ConfigError(f"{p}: cannot read config: {e}") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{p}: a config file must be a mapping of sections")
    data = apply_overrides(data, overrides or [])
    try:
        return cls.model_validate(data)
    except ValidationError as e:
        lines = [f"{'.'.join(map(str, err['loc']))}: {err['msg']}" for err in e.errors()]
        raise ConfigError("invalid config: " + "; ".join(lines)) from None
