"""Shared rich progress bar for long CLI jobs."""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Callable, Iterator

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

#: Width of output to a file or pipe (a log, CI) when COLUMNS is not set: rich's default of 80
#: cut tables short (``/camer...``). Wider tables wrap their cells (the CLI's tables fold long
#: values rather than cut them).
LOG_WIDTH = 200


def make_console() -> Console:
    """A rich console on stderr: the terminal's width, or :data:`LOG_WIDTH` (or ``$COLUMNS``) without one."""
    con = Console(stderr=True)
    if not con.is_terminal and not os.environ.get("COLUMNS"):
        con.width = LOG_WIDTH
    return con


console = make_console()


@contextmanager
def progress_bar(description: str, unit: str = "msgs") -> Iterator[Callable[[int, int], None]]:
    """Yield ``update(done, total)``; renders a bar with rate and ETA on stderr (hidden when not a TTY)."""
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn(f"{{task.speed:>7.1f}} {unit}/s" if False else ""), TimeElapsedColumn(), TimeRemainingColumn(),
                  console=console, transient=False, disable=not console.is_terminal) as prog:
        task = prog.add_task(description, total=None)

        def update(done: int, total: int) -> None:
            prog.update(task, completed=done, total=total or None)

        yield update
