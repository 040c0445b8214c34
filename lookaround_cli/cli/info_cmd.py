"""``lookaround info``: what is in a log or a dataset (argument handling and printing only)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from lookaround_cli.cli.app import app
from lookaround_cli.cli.progress import console
from lookaround_cli.errors import LookaroundError


@app.command(no_args_is_help=True)
def info(
    path: list[Path] = typer.Argument(..., help="A dataset folder, or logs (.bag files are merged, ROS 2 bag folder, .db3, .mcap)."),
    fmt: Optional[str] = typer.Option(None, "--format", help="Input format (detected when omitted)."),
) -> None:
    """Show a log's topics (and which ones ingest would pick), or a dataset's summary and warnings."""
    from lookaround_cli.io.formats import FOLDER_FORMATS, detect_formats, open_log

    kind = fmt or detect_formats(path)
    if kind == "dataset":
        from lookaround_cli.io.dataset import Dataset
        from lookaround_cli.io.dataset_info import dataset_warnings, format_dataset_summary, summarize_dataset

        ds = Dataset(path[0])
        summary = summarize_dataset(ds)
        console.print(format_dataset_summary(summary))
        for w in dataset_warnings(summary):
            console.print(f"[yellow]warning:[/] {w}")
        return
    if kind in FOLDER_FORMATS:
        console.print(f"{path[0]}: a {kind} folder; `lookaround ingest {path[0]} --out DIR` converts it")
        return
    from lookaround_cli.io.topic_select import choose_topics

    with open_log(path, kind) as reader:
        topics = reader.topics()
        try:
            choice = choose_topics(topics, source=", ".join(map(str, path)))
            picked = {choice.rgb: "colour", choice.depth: "depth"}
            if choice.info:
                picked[choice.info] = "camera info"
            if choice.pose_source != "tf":
                picked[choice.pose_source] = "pose"
            for t in choice.tf_topics:
                picked.setdefault(t, "pose (TF)" if choice.pose_source == "tf" else "static TF")
            problem = None
        except LookaroundError as e:
            picked, problem, choice = {}, str(e), None
        table = Table(title=f"{reader.description}: {', '.join(map(str, path))}")
        for col in ("topic", "type", "count", "rate Hz", "encoding", "size", "frame", "ingest uses"):
            table.add_column(col, overflow="fold")  # wrap a long topic name, never cut it
        for t in sorted(topics, key=lambda t: t.name):
            rate = t.rate_hz
            size = f"{t.width}x{t.height}" if t.width else ""
            table.add_row(t.name, t.msgtype, str(t.count), f"{rate:.1f}" if rate else "", t.encoding or "", size,
                          t.frame_id or "", f"[green]{picked[t.name]}[/]" if t.name in picked else "")
        console.print(table)
        starts = [t.start_ns for t in topics if t.start_ns is not None]
        ends = [t.end_ns for t in topics if t.end_ns is not None]
        if starts:
            console.print(f"duration {(max(ends) - min(starts)) * 1e-9:.2f} s, {sum(t.count for t in topics)} messages")
        if problem:
            from lookaround_cli.cli.flags import to_flags

            # the problem names config keys; the user gives them as `ingest` flags
            console.print(f"[yellow]ingest could not choose automatically:[/] {to_flags(problem, 'ingest')}")
        elif choice is not None:
            console.print("ingest would use: " + "; ".join(choice.notes))
