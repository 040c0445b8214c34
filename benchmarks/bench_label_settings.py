"""Benchmark: precision and recall of the map labels under label settings, on explored Table I datasets.

No fine-tuning: each variant relabels the datasets a Table I run explored (``ROWS/ROW/seedS/data/SCENE``,
with the off-the-shelf detections cached by the run and the simulator's ground truth attached by
ingest) and scores the labels against the ground truth of the same frames (IoU 0.5, class-aware;
crowd ignore regions are not labels). The map labels of SEAL and Disagreement Reconciliation are
the same masks, so one method is scored.

Used to choose Table I's label settings on *validation* scenes (``shifted-302``, ``shifted-303`` of
``benchmarks/results/table1_more_frames``), which are neither the explore scenes of the main table
nor its test scenes; the same variants are then reported on the main table's explore scenes.

Run (after the Table I runs that made the datasets)::

    .venv/bin/python -m benchmarks.bench_label_settings --rows benchmarks/results/table1_more_frames/rows \\
        --scenes shifted-302 shifted-303 --row-names random-goals look-around --tag validation
    .venv/bin/python -m benchmarks.bench_label_settings --rows benchmarks/results/table1_strict_support/rows \\
        --scenes shifted-300 shifted-301 --row-names random-goals frontier look-around --tag table1
    .venv/bin/python -m benchmarks.bench_label_settings --rows benchmarks/results/table1_long_detector_seeds/rows \\
        --scenes shifted-300 shifted-301 shifted-304 shifted-305 shifted-306 shifted-307 --seed 0 \\
        --tag long_detector_seed0 --variants "merge, support 0.2" "merge, support 0.2, mean class rule" \\
        "merge, support 0.2, label score 0.7"

Writes ``benchmarks/results/label_settings_TAG.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from lookaround_cli import __version__
from lookaround_cli.config_override import override
from lookaround_cli.errors import InputError
from lookaround_cli.evaluation.label_quality import label_quality
from lookaround_cli.labeling.config import LabelConfig
from lookaround_cli.labeling.pipeline import run_label

#: name -> LabelConfig keys over the defaults.
VARIANTS: dict[str, dict] = {
    "defaults (support 0.3)": {},
    "support 0.2": {"min_view_support": 0.2},
    "merge": {"merge_codetected": True},
    "merge, support 0.5": {"merge_codetected": True, "min_view_support": 0.5},
    "merge, support 0.2": {"merge_codetected": True, "min_view_support": 0.2},
    "merge, support 0.15": {"merge_codetected": True, "min_view_support": 0.15},
    "merge, support 0.1": {"merge_codetected": True, "min_view_support": 0.1},
    "merge, support 0.2, map score 0.4": {"merge_codetected": True, "min_view_support": 0.2, "map_score_threshold": 0.4},
    "merge, support 0.2, map score 0.3": {"merge_codetected": True, "min_view_support": 0.2, "map_score_threshold": 0.3},
    "merge, support 0.3, map score 0.3": {"merge_codetected": True, "min_view_support": 0.3, "map_score_threshold": 0.3},
    "merge, support 0.2, map score 0.6": {"merge_codetected": True, "min_view_support": 0.2, "map_score_threshold": 0.6},
    "merge, support 0.2, mean class rule": {"merge_codetected": True, "min_view_support": 0.2,
                                            "map": {"class_rule": "mean"}},
    "merge, support 0.2, label score 0.7": {"merge_codetected": True, "min_view_support": 0.2, "min_label_score": 0.7},
}


def score_variant(datasets: list[Path], keys: dict, work: Path) -> dict:
    """Label every dataset with one variant and pool the counts.

    Args:
        datasets: dataset folders with ``detections/offtheshelf`` and ``annotations/ground_truth.json``.
        keys: LabelConfig keys over the defaults.
        work: scratch folder for the label files.

    Returns:
        ``{"tp", "labels", "gt", "precision", "recall", "per_dataset": {name: {...}}, "seconds"}``.
    """
    cfg = override(LabelConfig(method="seal"), dict(keys, artefacts=False, viz_samples=0), "variant")
    tot = {"tp": 0, "labels": 0, "gt": 0}
    per: dict[str, dict] = {}
    t0 = time.perf_counter()
    for d in datasets:
        out = work / f"{d.parent.parent.parent.name}-{d.parent.parent.name}-{d.name}.json"
        run_label(d, "offtheshelf", out, cfg, overwrite=True)
        gt = json.loads((d / "annotations" / "ground_truth.json").read_text())
        q = label_quality(gt, json.loads(out.read_text())).to_dict()["overall"]
        per[f"{d.parent.parent.parent.name}/{d.name}"] = q
        for k in tot:
            tot[k] += q[k]
    return {**tot, "precision": tot["tp"] / tot["labels"] if tot["labels"] else None,
            "recall": tot["tp"] / tot["gt"] if tot["gt"] else None, "per_dataset": per,
            "seconds": round(time.perf_counter() - t0, 1)}


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", type=Path, required=True, help="the rows/ folder of a Table I run")
    ap.add_argument("--scenes", nargs="+", required=True, help="dataset names under ROW/seedS/data/")
    ap.add_argument("--row-names", nargs="+", default=["random-goals", "frontier", "look-around"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tag", default="validation")
    ap.add_argument("--variants", nargs="*", help="names of VARIANTS to run (default: all)")
    args = ap.parse_args()
    datasets = [args.rows / r / f"seed{args.seed}" / "data" / s for r in args.row_names for s in args.scenes]
    missing = [str(d) for d in datasets if not (d / "dataset.json").is_file()]
    if missing:
        raise SystemExit(f"error: not a dataset: {missing[0]}; run the Table I config that explores it first")
    names = args.variants or list(VARIANTS)
    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            if name not in VARIANTS:
                raise SystemExit(f"error: unknown variant {name!r} (known: {', '.join(VARIANTS)})")
            try:
                results[name] = {"keys": VARIANTS[name], **score_variant(datasets, VARIANTS[name], Path(tmp))}
            except InputError as e:
                raise SystemExit(f"error: {e}") from None
            r = results[name]
            print(f"{name:24s} P {_fmt(r['precision'])} R {_fmt(r['recall'])} labels {r['labels']} ({r['seconds']} s)", flush=True)
    res_dir = Path(__file__).resolve().parent / "results"
    doc = {"version": __version__, "python": platform.python_version(), "rows": str(args.rows), "scenes": args.scenes,
           "row_names": args.row_names, "seed": args.seed, "iou": 0.5, "results": results}
    (res_dir / f"label_settings_{args.tag}.json").write_text(json.dumps(doc, indent=1) + "\n")
    keys = list(next(iter(results.values()))["per_dataset"])
    lines = [f"# Map-label precision / recall under label settings ({args.tag})", "",
             f"Datasets: {', '.join(args.row_names)} (seed {args.seed}) x {', '.join(args.scenes)} of `{args.rows}`. "
             "Class-aware, IoU 0.5, against the ground truth of the same frames; pooled over the datasets. "
             "`python -m benchmarks.bench_label_settings` (its docstring gives the commands).", "",
             "| variant | precision | recall | labels | " + " | ".join(f"{k} P / R" for k in keys) + " |",
             "|---|---:|---:|---:|" + "---:|" * len(keys)]
    for name, r in results.items():
        cells = [f"{_fmt(r['per_dataset'][k]['precision'])} / {_fmt(r['per_dataset'][k]['recall'])}" for k in keys]
        lines.append(f"| {name} | {_fmt(r['precision'])} | {_fmt(r['recall'])} | {r['labels']} | " + " | ".join(cells) + " |")
    (res_dir / f"label_settings_{args.tag}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
