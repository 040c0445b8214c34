"""How much of a Table I cell's seed-to-seed spread is fine-tuning noise alone?

A Table I seed changes three things at once: the exploration (start poses, sensor noise, hence the
frames and their labels) and the fine-tuning seed. This reruns chosen first-seed cells of a finished
run on the *same* frames and labels with other fine-tuning seeds only, so the spread of those runs
is the fine-tuning's own (sampling order, augmentation, initialisation of nothing else).

Run (after ``lookaround bench table1 --config benchmarks/table1.yaml --out benchmarks/results/table1``)::

    .venv/bin/python -m benchmarks.table1_finetune_noise --config benchmarks/table1.yaml \\
        --run benchmarks/results/table1 --cells "Look Around/reconciliation" "frontier/reconciliation" --seeds 1 2

Writes ``RUN/finetune_noise/finetune_noise.json`` and ``.md`` (per-run eval reports beside them).
"""

from __future__ import annotations

import json
import os
import statistics

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one thread per fine-tuning process, before torch loads

from benchmarks.common import open_run, rerun_cells, rerun_parser, table_cell


def main() -> None:
    ap = rerun_parser(__doc__)
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2], help="fine-tuning seeds to add")
    args = ap.parse_args()
    doc = json.loads((args.run / "table1.json").read_text())
    run = open_run(args.config, args.run)
    first = run.cfg.seeds[0]
    variants = [(f"data{first}-finetune{s}", {"seed": s}) for s in args.seeds]
    done = rerun_cells(run, args.cells, variants, run.test_sets(), args.run / "finetune_noise", "t1noise", args.jobs)
    cells = {}
    seed_of = {name: v["seed"] for name, v in variants}
    for spec, name, r in done:
        row, column, s = *spec.split("/"), seed_of[name]
        base = table_cell(doc, row, column, first)
        e = cells.setdefault(f"{row}/{column}", {"data_seed": first, "finetune_seeds": {str(first): base["map50"]}})
        e["finetune_seeds"][str(s)] = r["map50"]
        print(f"{row} / {column}: data seed {first}, fine-tuning seed {s}: mAP@50 {100 * r['map50']:.2f}", flush=True)
    lines = ["# Table I: fine-tuning noise alone", "",
             f"Cells of `{args.run}` rerun on the frames and labels of data seed {first} with other fine-tuning seeds "
             "(`python -m benchmarks.table1_finetune_noise`). Box mAP@50 (%) on the same test set.", "",
             "| cell | " + " | ".join(f"fine-tuning seed {s}" for s in [first, *args.seeds]) + " | mean ± std | "
             "std over the table's seeds (exploration + fine-tuning) |",
             "|---|" + "---:|" * (len(args.seeds) + 3)]
    for name, e in cells.items():
        vals = [100 * v for v in e["finetune_seeds"].values()]
        e["mean"], e["std"] = statistics.mean(vals), statistics.stdev(vals)
        row, column = name.split("/")
        st = doc["table"][row][column]
        e["table_std"] = st.get("std")  # the table's numbers are percent already
        table_std = "-" if e["table_std"] is None else f"{e['table_std']:.2f}"
        lines.append(f"| {name} | " + " | ".join(f"{v:.2f}" for v in vals) + f" | {e['mean']:.2f} ± {e['std']:.2f} | {table_std} |")
    out_dir = args.run / "finetune_noise"
    (out_dir / "finetune_noise.json").write_text(json.dumps({"run": str(args.run), "cells": cells}, indent=1) + "\n")
    (out_dir / "finetune_noise.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
