"""Shared by the Table I rerun benchmarks (``table1_finetune_noise.py``, ``table1_finetune_sweep.py``):
open a finished run and fine-tune + score some of its first-seed cells again with other settings."""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lookaround_cli.bench.config import load_table1_config  # noqa: E402
from lookaround_cli.bench.table1 import Cell, Table1Run, run_cell, same_run, slug  # noqa: E402


def rerun_parser(doc: str) -> argparse.ArgumentParser:
    """The arguments every rerun script takes: ``--config``, ``--run``, ``--cells``, ``--jobs``."""
    ap = argparse.ArgumentParser(description=doc.split("\n")[0])
    ap.add_argument("--config", type=Path, required=True, help="the table1 config the run was made with")
    ap.add_argument("--run", type=Path, required=True, help="a finished table1 output folder")
    ap.add_argument("--cells", nargs="+", required=True, help='"ROW/COLUMN" (first-seed data and labels)')
    ap.add_argument("--jobs", type=int, default=2)
    return ap


def table_cell(doc: dict[str, Any], row: str, column: str, seed: int) -> dict[str, Any] | None:
    """The cell ``row / column / seed`` of a ``table1.json`` document (None when the table has none)."""
    return next((c for c in doc["cells"] if c["row"] == row and c["column"] == column and c["seed"] == seed), None)


def open_run(config: Path, run_dir: Path) -> Table1Run:
    """The finished run in ``run_dir``; exits when it was made with another config."""
    run = Table1Run(load_table1_config(config), run_dir)
    if not same_run(json.loads((run_dir / "config.json").read_text()), run.config_doc(), labels=False):
        raise SystemExit(f"error: {run_dir} was not made with {config}")
    return run


def rerun_cells(run: Table1Run, cells: list[str], variants: list[tuple[str, dict[str, Any]]], test_sets: list[Path],
                out_dir: Path, tag: str, jobs: int, seed: int | None = None,
                labels: dict[tuple[str, str], dict[str, str]] | None = None) -> list[tuple[str, str, dict[str, Any]]]:
    """Fine-tune and score each cell of one seed once per variant (done ones are read back).

    Args:
        cells: ``"ROW/COLUMN"`` specs.
        variants: ``(name, finetune overrides)``; ``name`` names the folder ``out_dir/ROW/COLUMN/NAME``.
        tag: prefix of the test sets' prediction-cache names, one per (cell, variant), so that two
            reruns scored at once never share one.
        seed: the table seed whose frames and labels are used (default: the first).
        labels: ``(cell spec, variant name) -> {dataset folder: label file}``: label files that
            replace the cell's own for that variant (the others keep theirs).

    Returns:
        ``(cell spec, variant name, run_cell result)`` in cell-major order.
    """
    first = run.cfg.seeds[0] if seed is None else seed
    args, keys = [], []
    for spec in cells:
        row, column = spec.split("/")
        for name, overrides in variants:
            a = run.cell_args(Cell(row, column, first), test_sets)
            a["finetune"] = {**a["finetune"], **overrides}
            swap = (labels or {}).get((spec, name), {})
            a["sources"] = [[d, swap.get(d, lab)] for d, lab in a["sources"]]
            a["out"] = str(out_dir / slug(row) / slug(column) / name)
            a["eval_name"] = f"{tag}-{slug(row)}-{slug(column)}-s{first}-{slug(name)}"
            args.append(a)
            keys.append((spec, name))
    with ProcessPoolExecutor(jobs) as ex:
        results = list(ex.map(run_cell, args))
    return [(spec, name, r) for (spec, name), r in zip(keys, results)]
