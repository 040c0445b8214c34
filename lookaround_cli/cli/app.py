"""The ``lookaround`` command: a typer app; each command lives in its own thin module."""

from __future__ import annotations

import os
import sys

# Before numpy loads: OpenBLAS worker threads spin after each matrix product and take the cores
# from Open3D's ray caster and torch (measured: 2x slower rendering on 2 cores).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# OpenCV's own log lines ("[ WARN:0@1.2] imread_(...)") would follow our one-line errors about the same image.
os.environ.setdefault("OPENCV_LOG_LEVEL", "FATAL")

from collections.abc import Callable

import typer
import typer.core
from rich.text import Text

from lookaround_cli import __version__
from lookaround_cli.cli.flags import command_of, to_flags
from lookaround_cli.cli.progress import make_console
from lookaround_cli.errors import LookaroundError

app = typer.Typer(
    name="lookaround",
    help="Improve a robot's object detector without human labels (Look Around + Disagreement Reconciliation).",
    rich_markup_mode="rich",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
err_console = make_console()
_state: dict = {"debug": False, "interrupt": None}

# A flag takes no value: typer's help shows "<bool>" beside every flag, which reads as if it wanted one.
_display_type_rich = typer.core.TyperOption.display_type_rich


def _flag_without_type(self: typer.core.TyperOption, ctx):
    if self.is_flag and not self.count:
        return None
    return _display_type_rich(self, ctx)


typer.core.TyperOption.display_type_rich = _flag_without_type  # type: ignore[method-assign]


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


def on_interrupt(note: str | Callable[[], str] | None) -> None:
    """Say what Ctrl-C would leave behind: the CLI prints ``note`` (or its result) after "interrupted".

    Commands call this before their long work, naming what is kept and how to resume, e.g.
    ``"detections done so far are kept in D; rerun the same command to resume"``.

    Args:
        note: the sentence, a function returning it (evaluated at the interrupt, so it can look at
            what exists then), or None to clear it.
    """
    _state["interrupt"] = note


def _register() -> None:
    """Import every ``lookaround_cli/cli/*_cmd.py``; each adds its command(s) to ``app`` on import."""
    import importlib
    import pkgutil

    import lookaround_cli.cli as pkg

    for mod in sorted(m.name for m in pkgutil.iter_modules(pkg.__path__)):
        if mod.endswith("_cmd"):
            importlib.import_module(f"lookaround_cli.cli.{mod}")


def _interrupted() -> int:
    note = _state["interrupt"]
    if callable(note):
        try:
            note = note()
        except Exception:  # the note must never hide the interrupt itself
            note = None
    err_console.print(Text.assemble(("interrupted", "bold yellow"), f": {note}" if note else ""), highlight=False, soft_wrap=True)
    return 130


def _usage_error(e: Exception) -> int:
    """Print a click usage error as click does (usage line, hint, message); its exit code (2)."""
    from typer import rich_utils

    if type(e).__name__ != "NoArgsIsHelpError":  # that one has printed the help already
        rich_utils.rich_format_error(e)  # type: ignore[arg-type]
    return int(getattr(e, "exit_code", 2))


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point: run the app, print user errors as one line, return the exit code.

    Exit codes: 0 success; 2 a problem with the input or a usage error; 130 interrupted (Ctrl-C);
    1 an internal error (a bug: the message says to rerun with ``--debug``).
    """
    try:  # the installed typer bundles its own click: `click.exceptions.ClickException` never matches
        from typer._click.exceptions import ClickException
    except ImportError:  # pragma: no cover - a typer that uses the click package again
        from click.exceptions import ClickException  # type: ignore[assignment]  # the same class in its own package

    _register()
    _state["interrupt"] = None
    args = argv if argv is not None else sys.argv[1:]
    debug = "--debug" in args
    try:
        rv = app(args=argv, standalone_mode=False, prog_name="lookaround")
    except LookaroundError as e:
        if debug:
            err_console.print_exception()
        # Text, not markup: messages quote things like 'lookaround[viz]' that rich would eat. One line,
        # even when a message quotes a library's multi-line text. Library messages name config keys;
        # the user of a command reads its flags.
        msg = to_flags(str(e) if "\n" not in str(e) else " ".join(str(e).split()), command_of(args))
        err_console.print(Text.assemble(("error: ", "bold red"), msg), highlight=False, soft_wrap=True)
        return e.exit_code
    except typer.Exit as e:
        return _interrupted() if e.exit_code == 130 else e.exit_code
    except KeyboardInterrupt:
        return _interrupted()
    except ClickException as e:  # usage errors (missing option, bad value, unknown command or flag)
        return _usage_error(e)
    except typer.Abort:
        return 1
    except Exception as e:
        if debug:
            err_console.print_exception()
        else:
            err_console.print(Text.assemble(("internal error: ", "bold red"),
                                            f"{type(e).__name__}: {e} (rerun with --debug for the traceback)"),
                              highlight=False, soft_wrap=True)
        return 1
    # standalone_mode=False: typer turns Ctrl-C into Exit(130) and *returns* its code.
    if isinstance(rv, int) and not isinstance(rv, bool) and rv != 0:
        return _interrupted() if rv == 130 else rv
    return 0


if __name__ == "__main__":
    sys.exit(main())
