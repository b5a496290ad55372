"""The ``amprl`` command: thin wiring from flags to the library. Errors print one line, no traceback."""

from __future__ import annotations

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering by default; must precede `import mujoco`

import typer  # noqa: E402

from amprl.cli import motions  # noqa: E402
from amprl.cli import run_tools  # noqa: E402
from amprl.cli import train as train_cmd  # noqa: E402
from amprl.errors import AmprlError  # noqa: E402

app = typer.Typer(
    help="amprl: train MuJoCo characters with Adversarial Motion Priors (Peng et al. 2021).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
app.add_typer(motions.app, name="motions")
app.command()(train_cmd.train)
app.command("eval")(run_tools.eval_cmd)
app.command("render")(run_tools.render_cmd)
app.command("plot")(run_tools.plot_cmd)
app.command("export")(run_tools.export_cmd)


def main() -> None:
    try:
        app()
    except AmprlError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
