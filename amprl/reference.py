"""Reference pages generated from the code: ``docs/configuration.md`` from :class:`amprl.config.Config`,
``docs/metrics.md`` from :data:`amprl.telemetry.METRICS`.

    python -m amprl.reference            # rewrite the pages
    python -m amprl.reference --check    # exit 1 naming the stale page (a test runs this check)

Each config key's row comes from its pydantic field: type, default and description (which cites its
source or measurement), so the page cannot drift from the code.
"""

from __future__ import annotations

import argparse
import sys
import typing
from pathlib import Path

from pydantic import BaseModel

from amprl.config import TASK_DISCOUNT, Config
from amprl.config_resume import RESUME_MAY_CHANGE

DOCS = Path(__file__).resolve().parents[1] / "docs"


def type_name(t) -> str:
    origin, args = typing.get_origin(t), typing.get_args(t)
    if origin is typing.Literal:
        return " \\| ".join(f"`{a}`" if isinstance(a, str) else f"`{str(a).lower()}`" for a in args)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        return " \\| ".join(type_name(a) for a in args if a is not type(None)) + (
            " \\| `null`" if type(None) in args else "")
    if origin in (list, tuple):
        inner = ", ".join(type_name(a) for a in args if a is not Ellipsis)
        return f"{origin.__name__}[{inner}]"
    return getattr(t, "__name__", str(t))


def default_text(field) -> str:
    value = field.get_default(call_default_factory=True)
    if value is None:
        return "`null`"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    return f"`{value}`"


def configuration_page() -> str:
    defaults = Config()
    lines = ["# Configuration reference", "",
             "Generated from `amprl/config.py` by `python -m amprl.reference` (a test fails when this page is stale).",
             "Set a key with `--set section.key=value` (values are YAML) or a `--config` YAML file of sections; "
             "the two drivers take the same keys. A run folder's `config.yaml` holds the resolved config it was "
             "started with. Sources in brackets: [paper] the AMP paper, [code] the authors' released code, [cpu] "
             "sized for a 2-core CPU box, [measured] a benchmark of ours. **resume**: may change on `--resume`. "
             "Options measured and not adopted are gone: [changelog](changelog.md).", ""]
    for name, f in Config.model_fields.items():
        section = getattr(defaults, name)
        if not isinstance(section, BaseModel):  # (config_version: a stamp, not a setting)
            continue
        doc = (type(section).__doc__ or "").strip().splitlines()
        lines += [f"## `{name}`", ""] + ([doc[0], ""] if doc else [])
        lines += ["| key | type | default | resume | description |", "|---|---|---|---|---|"]
        for key, field in type(section).model_fields.items():
            if name == "ppo" and key == "gamma":  # (resolved from the task when the config is built)
                default = "`null`: the task's (" + ", ".join(f"{t} {g}" for t, g in TASK_DISCOUNT.items()) + ")"
            else:
                default = default_text(field)
            desc = (field.description or "").replace("|", "\\|").replace("\n", " ")
            resume = "yes" if f"{name}.{key}" in RESUME_MAY_CHANGE else ""
            lines.append(f"| `{name}.{key}` | {type_name(field.annotation)} | {default} | {resume} | {desc} |")
        lines.append("")
    return "\n".join(lines)


def metrics_page() -> str:
    from amprl.telemetry import METRICS

    lines = ["# Metrics reference", "",
             "Generated from `amprl/telemetry.py` by `python -m amprl.reference` (a test fails when this page is "
             "stale). Every process serves its own registry (`--metrics-port`); every series carries `run_id` and "
             "`role` (trainer, learner, discriminator, replay, actor). Counters end in `_total`, times are seconds, "
             "sizes bytes, fractions `_ratio`; histograms have `_bucket`/`_sum`/`_count`. Labels beyond `run_id` "
             "and `role` are listed. [Observability](observability.md) shows how to scrape and chart them.", "",
             "| metric | type | extra labels | meaning |", "|---|---|---|---|"]
    for name, (kind, help_text, labels) in METRICS.items():
        extra = ", ".join(f"`{x}`" for x in labels) or "—"
        meaning = help_text.replace("|", "\\|")
        lines.append(f"| `{name}` | {kind} | {extra} | {meaning} |")
    return "\n".join(lines) + "\n"


PAGES = {"configuration.md": configuration_page, "metrics.md": metrics_page}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if a page differs from the code")
    a = ap.parse_args(argv)
    stale = []
    for name, make in PAGES.items():
        path, text = DOCS / name, make()
        if a.check:
            if not path.exists() or path.read_text() != text:
                stale.append(str(path))
        else:
            path.write_text(text)
            print(f"wrote {path}")
    if stale:
        print(f"stale: {', '.join(stale)}; regenerate with python -m amprl.reference", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
