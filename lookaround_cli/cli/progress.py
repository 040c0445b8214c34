"""Shared rich progress bar for long CLI jobs."""

from __future__ import annotations

from contextlib import contextmanager
from typing import Callable, Iterator

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

console = Console(stderr=True)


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
