"""`lookaround bench`: experiments over the whole pipeline (the paper's Table I)."""

from __future__ import annotations

import shlex
import sys
import time
from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from lookaround_cli.cli.app import app
from lookaround_cli.cli.progress import console, progress_bar

bench_app = typer.Typer(help="Experiments over the whole pipeline.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


@bench_app.command("table1")
def table1_cmd(
    config: Optional[Path] = typer.Option(None, "--config", "-c", help="YAML/TOML/JSON with the experiment (see benchmarks/table1.yaml); over the preset."),
    out: Path = typer.Option(Path("benchmarks/results/table1"), "--out", "-o", help="Output folder (resumable: rerun to continue)."),
    quick: bool = typer.Option(False, "--quick", help="The quick preset: one row (Look Around), two columns (self-training, reconciliation), the bundled target scene; a few minutes."),
    steps: Optional[int] = typer.Option(None, "--steps", min=1, help="Exploration steps per scene (frames per row = scenes x (steps + 1))."),
    epochs: Optional[int] = typer.Option(None, "--epochs", min=1, help="Fine-tuning epochs of every cell."),
    test_views: Optional[int] = typer.Option(None, "--test-views", min=1, help="Viewpoints per test scene."),
    jobs: Optional[int] = typer.Option(None, "--jobs", "-j", min=1, help="Cells fine-tuned in parallel processes."),
    detector: Optional[str] = typer.Option(None, "--detector", help="The off-the-shelf detector checkpoint."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Start again when --out holds a run of another config."),
) -> None:
    """Reproduce the paper's Table I: exploration policies x perception methods, mAP@50 on unseen test scenes.

    Each cell runs explore -> ingest -> detect -> label -> finetune -> eval; writes table1.md, table1.json,
    per-cell reports and pictures into --out.
    """
    from lookaround_cli.bench.config import QUICK, Table1Config, load_table1_config
    from lookaround_cli.bench.table1 import run_table1

    base = QUICK if quick else Table1Config()
    cfg = load_table1_config(config, base, {"steps_per_scene": steps, "test_views": test_views, "jobs": jobs, "detector": detector,
                                            "finetune": None if epochs is None else {"epochs": epochs}})
    t0 = time.time()

    def log(msg: str) -> None:
        console.print(f"[dim]{time.strftime('%H:%M:%S')} {time.time() - t0:6.0f} s[/] {msg}")

    doc = run_table1(cfg, out, overwrite=overwrite, log=log, preset="quick" if quick else ("config" if config else "full"),
                     bar=lambda d, u: progress_bar(d, unit=u), command="lookaround " + " ".join(shlex.quote(a) for a in sys.argv[1:]))
    t = Table(title=f"Table I: mAP@50 (%) on the unseen test scenes; off-the-shelf {100 * doc['off_the_shelf']['map50']:.2f}")
    t.add_column("exploration policy")
    for c in cfg.columns:
        t.add_column(c, justify="right")
    for row in doc["rows"]:
        vals = []
        for c in cfg.columns:
            st = doc["table"][row].get(c)
            vals.append("-" if st is None else f"{st['mean']:.2f}" + (f" ± {st['std']:.2f}" if st["n"] > 1 else ""))
        t.add_row(row, *vals)
    console.print(t)
    console.print(f"table: {Path(out) / 'table1.md'}; every number: {Path(out) / 'table1.json'}")
    console.print(f"pictures: {', '.join(str(Path(out) / p) for p in doc['pictures'])}")
