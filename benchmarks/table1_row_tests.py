"""Significance of a finished Table I run's differences: every cell against the off-the-shelf
detector, and Look Around against each baseline row, column by column.

For every (row, column) with 2 or more seeds: the mean, the sample standard deviation, the gain
over the off-the-shelf detector and a one-sample t-test of the seeds against it. For every column,
Look Around against each other row over the seeds both have: the mean difference, Welch's t-test,
the t-test paired by seed (a seed fixes the start poses and the sensor noise in every row) and in
how many seeds Look Around is ahead (scipy.stats).

Run (after the table)::

    .venv/bin/python -m benchmarks.table1_row_tests --run benchmarks/results/table1_long_detector_seeds

Writes ``RUN/row_tests.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats


from lookaround_cli.io.atomic import write_bytes_atomic, write_json_atomic


def cell_seeds(table1: dict[str, Any]) -> dict[tuple[str, str], dict[int, float]]:
    """(row, column) -> {seed: mAP@50 in %} of a table1.json document."""
    out: dict[tuple[str, str], dict[int, float]] = {}
    for c in table1["cells"]:
        out.setdefault((c["row"], c["column"]), {})[int(c["seed"])] = 100 * float(c["map50"])
    return out


def row_tests(table1: dict[str, Any], focus: str = "Look Around") -> dict[str, Any]:
    """The tests of the module docstring (p-values None where a test is undefined)."""
    off = 100 * float(table1["off_the_shelf"]["map50"])
    cells = cell_seeds(table1)
    against_off = []
    for (row, col), v in cells.items():
        x = np.array([v[s] for s in sorted(v)])
        p = float(stats.ttest_1samp(x, off).pvalue) if len(x) >= 2 and x.std() > 0 else None
        against_off.append({"row": row, "column": col, "n": len(x), "mean": float(x.mean()),
                            "std": float(x.std(ddof=1)) if len(x) >= 2 else None, "gain": float(x.mean() - off), "p": p})
    pairs = []
    for (row, col), v in cells.items():
        mine = cells.get((focus, col))
        if row == focus or mine is None:
            continue
        seeds = sorted(set(mine) & set(v))
        if len(seeds) < 2:
            continue
        x, y = np.array([mine[s] for s in seeds]), np.array([v[s] for s in seeds])
        pairs.append({"column": col, "other": row, "n": len(seeds), "diff": float((x - y).mean()),
                      "welch_p": float(stats.ttest_ind(x, y, equal_var=False).pvalue),
                      "paired_p": float(stats.ttest_rel(x, y).pvalue) if np.any(x != y) else None,
                      "ahead": int((x > y).sum())})
    return {"off_the_shelf": off, "focus": focus, "cells": against_off, "focus_against": pairs}


def _p(p: float | None) -> str:
    return "-" if p is None else ("< 0.001" if p < 0.001 else f"{p:.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", type=Path, required=True, help="a finished table1 output folder")
    ap.add_argument("--focus", default="Look Around", help="the row compared with the others")
    args = ap.parse_args()
    path = args.run / "table1.json"
    if not path.is_file():
        raise SystemExit(f"error: {path} not found: run the table first")
    res = row_tests(json.loads(path.read_text()), args.focus)
    lines = [f"# Significance of the differences in `{args.run}`", "",
             f"Off-the-shelf mAP@50 {res['off_the_shelf']:.2f}. `python -m benchmarks.table1_row_tests --run {args.run}`.", "",
             "| row | column | seeds | mean ± std | gain | p (t-test against off-the-shelf) |", "|---|---|---:|---:|---:|---:|"]
    for c in res["cells"]:
        sd = "" if c["std"] is None else f" ± {c['std']:.2f}"
        lines.append(f"| {c['row']} | {c['column']} | {c['n']} | {c['mean']:.2f}{sd} | {c['gain']:+.2f} | {_p(c['p'])} |")
    lines += ["", f"{res['focus']} against each other row, over the seeds both have:", "",
              "| column | other row | seeds | difference | Welch p | paired p | ahead in |", "|---|---|---:|---:|---:|---:|---:|"]
    for q in res["focus_against"]:
        lines.append(f"| {q['column']} | {q['other']} | {q['n']} | {q['diff']:+.2f} | {_p(q['welch_p'])} | "
                     f"{_p(q['paired_p'])} | {q['ahead']} of {q['n']} |")
    write_json_atomic(args.run / "row_tests.json", res)
    write_bytes_atomic(args.run / "row_tests.md", ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    main()
