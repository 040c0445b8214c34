"""The ``lookaround`` command: a typer app; each command lives in its own thin module."""

from __future__ import annotations

import os
import sys

# Before numpy loads: OpenBLAS worker threads spin after each matrix product and take the cores
# from Open3D's ray caster and torch (measured: 2x slower rendering on 2 cores).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import typer
from rich.console import Console
from rich.text import Text

from lookaround_cli import __version__
from lookaround_cli.errors import LookaroundError

app = typer.Typer(
    name="lookaround",
    help="Improve a robot's object detector without human labels (Look Around + Disagreement Reconciliation).",
    rich_markup_mode="rich",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
err_console = Console(stderr=True)
_state = {"debug": False}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"lookaround {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks on errors."),
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
) -> None:
    _state["debug"] = debug


def _register() -> None:
    """Import every ``lookaround_cli/cli/*_cmd.py``; each adds its command(s) to ``app`` on import."""
    import importlib
    import pkgutil

    import lookaround_cli.cli as pkg

    for mod in sorted(m.name for m in pkgutil.iter_modules(pkg.__path__)):
        if mod.endswith("_cmd"):
            importlib.import_module(f"lookaround_cli.cli.{mod}")


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point: run the app, print user errors as one line, return the exit code."""
    _register()
    debug = "--debug" in (argv if argv is not None else sys.argv[1:])
    try:
        app(args=argv, standalone_mode=False)
    except LookaroundError as e:
        if debug:
            err_console.print_exception()
        # Text, not markup: messages quote things like 'lookaround[viz]' that rich would eat.
        err_console.print(Text.assemble(("error: ", "bold red"), str(e)), highlight=False, soft_wrap=True)
        return e.exit_code
    except typer.Exit as e:
        return e.exit_code
    except KeyboardInterrupt:
        err_console.print("[yellow]interrupted[/]")
        return 130
    except Exception as e:  # click usage errors arrive here too
        import click

        if isinstance(e, click.exceptions.ClickException):
            e.show()
            return e.exit_code
        if isinstance(e, click.exceptions.Abort):
            return 1
        if debug:
            err_console.print_exception()
        else:
            err_console.print(Text.assemble(("internal error: ", "bold red"),
                                            f"{type(e).__name__}: {e} (rerun with --debug for the traceback)"), highlight=False)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
