"""Reading a config: a YAML file or a shipped recipe, ``--set key=value`` overrides on top, validated into a
pydantic model, every mistake one :class:`~amprl.errors.ConfigError` line (the model classes: :mod:`amprl.config`)."""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import ValidationError

from amprl.config_compat import refuse_retired, strip_retired
from amprl.errors import ConfigError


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
        try:
            cur[parts[-1]] = yaml.safe_load(value)
        except yaml.YAMLError as e:
            problem = str(e).splitlines()[0]
            raise ConfigError(f"override '{item}': the value is not valid YAML ({problem})") from None
    return data


def resolve_config_path(path: str | Path) -> Path:
    """A YAML file, or the name of a shipped recipe (``deepmimic``: :mod:`amprl.recipes`)."""
    from amprl.recipes import recipe_names, recipe_path

    p = Path(path)
    if not p.exists() and recipe_path(str(path)) is not None:
        return recipe_path(str(path))
    if not p.exists():
        raise ConfigError(f"{p}: no such config file, and not a shipped recipe ({', '.join(recipe_names())})")
    return p


def load_model(cls, path: str | Path | None = None, overrides: list[str] | None = None, saved: bool = False):
    """``cls`` from a YAML file (or a recipe) and ``--set`` overrides; ``saved``: the file is a run folder's own
    config.yaml, whose retired keys are dropped (a user's file or --set naming one is refused)."""
    data: dict = {}
    if path is not None:
        p = resolve_config_path(path)
        try:
            data = yaml.safe_load(p.read_text()) or {}
        except (OSError, yaml.YAMLError) as e:
            raise ConfigError(f"{p}: cannot read config: {e}") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{p}: a config file must be a mapping of sections")
        if not saved:
            refuse_retired(data, str(p))
    retired = strip_retired(data) if saved else {}
    refuse_retired(apply_overrides({}, overrides or []), "--set")
    data = apply_overrides(data, overrides or [])
    try:
        model = cls.model_validate(data)
        if retired:
            model._retired = retired
        return model
    except ValidationError as e:
        lines = [": ".join(filter(None, (".".join(map(str, err["loc"])), err["msg"]))) for err in e.errors()]
        raise ConfigError("invalid config: " + "; ".join(lines)) from None
