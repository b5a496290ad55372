"""The ``amprl`` command: thin wiring from flags to the library.

Exit codes, the same for every command:
  0    success (also a training run stopped cleanly with Ctrl-C: its checkpoint is written)
  1    a bug in amprl: a traceback, then a line saying so
  2    a mistake in the input (flag, file, config, run folder): one line ``error: …`` naming it, no traceback
  130  aborted by a second Ctrl-C
"""

from __future__ import annotations

import os
import sys
import traceback

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering by default; must precede `import mujoco`

import typer  # noqa: E402

from amprl.cli import characters  # noqa: E402
from amprl.cli import motions  # noqa: E402
from amprl.cli import run_tools  # noqa: E402
from amprl.cli import services  # noqa: E402
from amprl.cli import sweep as sweep_cmd  # noqa: E402
from amprl.cli import train as train_cmd  # noqa: E402
from amprl.errors import AmprlError  # noqa: E402

app = typer.Typer(
    help="amprl: train MuJoCo characters with Adversarial Motion Priors (Peng et al. 2021).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
app.add_typer(motions.app, name="motions")
app.add_typer(characters.app, name="characters")
app.command()(train_cmd.train)
app.command("eval")(run_tools.eval_cmd)
app.command("render")(run_tools.render_cmd)
app.command("plot")(run_tools.plot_cmd)
app.command("export")(run_tools.export_cmd)
app.command("replay")(services.replay_cmd)
app.command("actor")(services.actor_cmd)
app.command("learner")(services.learner_cmd)
app.command("discriminator")(services.discriminator_cmd)
app.command("health")(services.health_cmd)
app.command("sweep")(sweep_cmd.sweep_cmd)
app.add_typer(services.cluster_app, name="cluster")


def one_line(text: str) -> str:
    return " ".join(str(text).split())


def main(argv: list[str] | None = None) -> None:
    try:
        code = app(args=argv, standalone_mode=False)
    except AmprlError as e:
        print(f"error: {one_line(e)}", file=sys.stderr)
        sys.exit(2)
    except OSError as e:  # a file the user named: missing, unwritable, disk full, …
        where = f"{e.filename}: " if e.filename else ""
        print(f"error: {where}{one_line(e.strerror or e)}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("error: aborted (Ctrl-C)", file=sys.stderr)
        sys.exit(130)
    except Exception as e:
        if type(e).__name__ == "NoArgsIsHelpError":  # `amprl` or `amprl motions` alone: the help was printed
            sys.exit(0)
        if hasattr(e, "format_message") and hasattr(e, "exit_code"):  # a usage error from the flag parser
            ctx = getattr(e, "ctx", None)
            hint = f" (see {ctx.command_path} --help)" if ctx is not None else ""
            print(f"error: {one_line(e.format_message())}{hint}", file=sys.stderr)
            sys.exit(2)
        traceback.print_exc()
        print(f"internal error: this is a bug in amprl ({type(e).__name__}); please report it with the traceback above",
              file=sys.stderr)
        sys.exit(1)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
