"""Choose a Table I fine-tuning setting on validation scenes, on fixed frames and labels.

Fine-tuning seeds alone move a Table I cell by a standard deviation of 0.1-0.7 points on fixed data
(``benchmarks/table1_finetune_noise.py``), far less than the table's seeds, so settings are compared
on the same first-seed frames and labels. This reruns chosen cells of a finished run with one fine-tuning key
set to each of several values and scores them on *validation* test scenes (other scenes of the same
family, neither explored nor in the table's test set), so that the choice does not look at the test
set.

Run (after the table)::

    .venv/bin/python -m benchmarks.table1_finetune_sweep --config benchmarks/table1.yaml \\
        --run benchmarks/results/table1 --cells "Look Around/reconciliation" "frontier/reconciliation" \\
        --key distill_weight --values 0 0.5 1 2 4 --val-scenes shifted:110 shifted:111

Writes ``RUN/finetune_sweep/KEY.json`` and ``.md``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
from pathlib import Path

import yaml

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one thread per fine-tuning process, before torch loads

from benchmarks.common import open_run, rerun_cells, rerun_parser

from lookaround_cli.bench.table1 import Table1Run, evaluate_on


def off_the_shelf_val(run: Table1Run, val_sets: list[Path], out: Path) -> float:
    """mAP@50 (%) of the run's off-the-shelf detector on the validation sets (read back from
    ``out/metrics.json`` once computed), the reference the swept cells are to beat."""
    metrics = out / "metrics.json"
    if not metrics.is_file():
        evaluate_on(run.cfg.detector, val_sets, "t1sweep_offtheshelf", out, run.cfg.finetune.get("threads"))
    return 100 * json.loads(metrics.read_text())["boxes"]["map50"]


def main() -> None:
    ap = rerun_parser(__doc__)
    ap.add_argument("--key", required=True, help="a finetune (TrainConfig) key, e.g. distill_weight")
    ap.add_argument("--values", nargs="+", required=True, help="values (YAML scalars)")
    ap.add_argument("--val-scenes", nargs="+", required=True, help="validation test scenes (not in the table)")
    args = ap.parse_args()
    run = open_run(args.config, args.run)
    cfg = run.cfg
    clash = set(args.val_scenes) & (set(cfg.test_scenes) | set(cfg.explore_scenes))
    if clash:
        raise SystemExit(f"error: validation scenes {sorted(clash)} are explore or test scenes of the table")
    val_sets = Table1Run(dataclasses.replace(cfg, test_scenes=tuple(args.val_scenes)), args.run).test_sets()
    values = [yaml.safe_load(v) for v in args.values]
    out_dir = args.run / "finetune_sweep" / args.key
    value_of = {f"{args.key}={v}": v for v in values}
    variants = [(name, {args.key: v}) for name, v in value_of.items()]
    done = [(spec, value_of[name], r) for spec, name, r in
            rerun_cells(run, args.cells, variants, val_sets, out_dir, "t1sweep", args.jobs)]
    table: dict[str, dict[str, float]] = {}
    for spec, v, r in done:
        table.setdefault(spec, {})[str(v)] = 100 * r["map50"]
        print(f"{spec}: {args.key}={v}: validation mAP@50 {100 * r['map50']:.2f}", flush=True)
    current = cfg.finetune.get(args.key)
    # the mean is of the label-free cells: a ground-truth cell, when swept too, is the ceiling beside them
    free = [s for s in table if not s.endswith("/ground-truth")] or list(table)
    mean = {str(v): statistics.mean(table[s][str(v)] for s in free) for v in values}
    lines = [f"# Table I fine-tuning sweep: `{args.key}` on validation scenes", "",
             f"First-seed frames and labels of `{args.run}`, fine-tuned with `{args.key}` set to each value (the table "
             f"uses {current}); box mAP@50 (%) on {cfg.test_views} views of each of {', '.join(args.val_scenes)} "
             "(validation scenes: neither explored nor in the table's test set). "
             "`python -m benchmarks.table1_finetune_sweep` (its docstring gives the command).", "",
             "| cell | " + " | ".join(f"{args.key} = {v}" for v in values) + " |", "|---|" + "---:|" * len(values)]
    for spec, row in table.items():
        lines.append(f"| {spec} | " + " | ".join(f"{row[str(v)]:.2f}" for v in values) + " |")
    lines.append(f"| mean{'' if free == list(table) else ' of the label-free cells'} | " + " | ".join(f"{mean[str(v)]:.2f}" for v in values) + " |")
    off = off_the_shelf_val(run, val_sets, args.run / "finetune_sweep" / "offtheshelf_val")
    lines += ["", f"Off the shelf (`{cfg.detector}`) on the same {len(val_sets) * cfg.test_views} views: {off:.2f} "
              "(`offtheshelf_val/report.md`)."]
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir.parent / f"{args.key}.json").write_text(json.dumps(
        {"run": str(args.run), "key": args.key, "values": values, "val_scenes": args.val_scenes,
         "test_views": cfg.test_views, "table_value": current, "map50": table, "mean": mean,
         "off_the_shelf_map50": off}, indent=1) + "\n")
    (out_dir.parent / f"{args.key}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
