"""Which flaw of the pseudo-labels holds Table I's label-free cells back: false labels or missed objects?

A diagnosis, not a method: it uses the simulator's ground truth of the explored frames, which no
label-free cell may see. For chosen cells of a finished run it repairs the cell's map labels in one
way at a time, fine-tunes with the table's recipe on the same frames and scores on the table's test
set:

- ``precise``: the false labels are dropped (every label not matched, class-aware at box IoU 0.5,
  to a ground-truth object of its frame): precision 1, the recall of the labels.
- ``complete``: the objects the labels miss are added from the ground truth (box, mask, class,
  instance), the false labels stay: recall 1, the false labels of the labels.

Ignore regions (crowd annotations) are kept as they are. With the table's own cell (as labelled)
and its ground-truth cell (precise *and* complete; fine-tuned here for seeds the table has no
ground-truth cell for) this splits the gap between the label-free cell
and the ground-truth ceiling into the part the false labels cost and the part the missed objects
cost.

Run (after ``lookaround bench table1 --config benchmarks/table1.yaml --out benchmarks/results/table1``)::

    .venv/bin/python -m benchmarks.table1_label_oracle --config benchmarks/table1.yaml \\
        --run benchmarks/results/table1 --cells "Look Around/reconciliation" "frontier/reconciliation" --seeds 0 1

Writes ``RUN/label_oracle/label_oracle.json`` and ``.md`` (the repaired label files and per-run eval
reports beside them).
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one thread per fine-tuning process, before torch loads

from benchmarks.common import open_run, rerun_cells, rerun_parser, table_cell

from lookaround_cli.bench.table1 import slug
from lookaround_cli.evaluation.label_quality import PRCounts, greedy_match, label_quality
from lookaround_cli.io.atomic import write_json_atomic

VARIANTS = ("precise", "complete")
#: Added ground-truth objects get instance ids above every map instance id of the file.
GT_ID_OFFSET = 1_000_000


def match_labels(labels: list[dict], gts: list[dict], iou: float = 0.5) -> tuple[set[int], set[int]]:
    """Class-aware matching of one frame's labels to its ground truth, by the rule of
    :func:`lookaround_cli.evaluation.label_quality.label_quality` (each class on its own).

    Args:
        labels: the frame's label annotations (non-crowd), ``category_id`` in the ground truth's ids.
        gts: the frame's non-crowd ground-truth annotations.
        iou: box IoU threshold.

    Returns:
        ``(indices of matched labels, indices of matched ground truth)``.
    """
    hit: set[int] = set()
    used: set[int] = set()
    for cid in {a["category_id"] for a in labels}:
        li = [i for i, a in enumerate(labels) if a["category_id"] == cid]
        gi = [j for j, g in enumerate(gts) if g["category_id"] == cid]
        pairs = greedy_match(np.array([labels[i]["bbox"] for i in li], np.float64).reshape(-1, 4),
                             np.array([labels[i].get("score", 1.0) for i in li], np.float64),
                             np.array([gts[j]["bbox"] for j in gi], np.float64).reshape(-1, 4), iou)
        hit.update(li[i] for i, _ in pairs)
        used.update(gi[j] for _, j in pairs)
    return hit, used


def repair(labels: dict, gt: dict, variant: str) -> dict:
    """A copy of a COCO label file with its false labels dropped or its missed objects added.

    Args:
        labels: the label file (``lookaround label`` output), matched to ``gt`` by image file name
            and class name.
        gt: the ground truth of the same frames.
        variant: ``"precise"`` or ``"complete"``.
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    gt_img = {im["file_name"]: int(im["id"]) for im in gt["images"]}
    lab_img = {int(im["id"]): im["file_name"] for im in labels["images"]}
    gt_cat = {c["name"]: int(c["id"]) for c in gt["categories"]}
    gt_name = {int(c["id"]): c["name"] for c in gt["categories"]}
    lab_cat = {c["name"]: int(c["id"]) for c in labels["categories"]}
    to_gt_cat = {int(c["id"]): gt_cat.get(c["name"]) for c in labels["categories"]}
    gts: dict[int, list[dict]] = {}
    for g in gt["annotations"]:
        if not g.get("iscrowd", 0):
            gts.setdefault(int(g["image_id"]), []).append(g)
    frames: dict[int, list[dict]] = {}
    kept: list[dict] = []
    for a in labels["annotations"]:
        if a.get("iscrowd", 0):
            kept.append(a)
        else:
            frames.setdefault(int(a["image_id"]), []).append(a)
    next_id = max((int(a["id"]) for a in labels["annotations"]), default=0) + 1
    for img_id, fname in lab_img.items():
        anns = frames.get(img_id, [])
        g = gts.get(gt_img.get(fname, -1), [])
        hit, used = match_labels([dict(a, category_id=to_gt_cat.get(int(a["category_id"]))) for a in anns], g)
        if variant == "precise":
            kept.extend(a for i, a in enumerate(anns) if i in hit)
            continue
        kept.extend(anns)
        for j, o in enumerate(g):
            name = gt_name[int(o["category_id"])]
            if j in used or name not in lab_cat:
                continue
            kept.append({"id": next_id, "image_id": img_id, "category_id": lab_cat[name], "iscrowd": 0,
                         "bbox": o["bbox"], "area": o["area"], "segmentation": o["segmentation"],
                         "instance_id": GT_ID_OFFSET + int(o["instance_id"]), "score": 1.0})
            next_id += 1
    return {**labels, "annotations": kept}


def main() -> None:
    ap = rerun_parser(__doc__)
    ap.add_argument("--seeds", nargs="+", type=int, default=[0], help="table seeds whose frames and labels are repaired")
    args = ap.parse_args()
    run = open_run(args.config, args.run)
    doc = json.loads((args.run / "table1.json").read_text())
    out_dir = args.run / "label_oracle"
    report: dict[str, Any] = {"run": str(args.run), "cells": {}}
    for seed in args.seeds:
        swaps: dict[tuple[str, str], dict[str, str]] = {}
        for spec in args.cells:
            row, column = spec.split("/")
            quality: dict[str, dict] = {}
            for variant in VARIANTS:
                counts = PRCounts()
                for scene in run.cfg.explore_scenes:
                    d = run.data_dir(row, seed, scene)
                    gt = json.loads((d / "annotations" / "ground_truth.json").read_text())
                    fixed = repair(json.loads((d / "labels" / f"{column}.json").read_text()), gt, variant)
                    p = out_dir / slug(row) / slug(column) / f"seed{seed}-{variant}" / "labels" / f"{slug(scene)}.json"
                    write_json_atomic(p, fixed)
                    swaps.setdefault((spec, f"seed{seed}-{variant}"), {})[str(d)] = str(p)
                    q = label_quality(gt, fixed).overall
                    counts.tp, counts.labels, counts.gt = counts.tp + q.tp, counts.labels + q.labels, counts.gt + q.gt
                quality[variant] = counts.to_dict()
            report["cells"].setdefault(spec, {})[str(seed)] = {"label_quality": quality}
        variants = [(f"seed{seed}-{v}", {}) for v in VARIANTS]
        done = rerun_cells(run, args.cells, variants, run.test_sets(), out_dir, "t1oracle", args.jobs,
                           seed=seed, labels=swaps)
        # the ceiling of each cell's frames: the table's ground-truth cell, or fine-tuned here when
        # the table has none for this seed (it runs that column with the first seed only)
        need = [spec for spec in args.cells if not table_cell(doc, spec.split("/")[0], "ground-truth", seed)]
        gt_runs = {spec.split("/")[0]: r for spec, _, r in rerun_cells(
            run, [f"{spec.split('/')[0]}/ground-truth" for spec in need], [(f"seed{seed}", {})], run.test_sets(),
            out_dir, "t1oracle", args.jobs, seed=seed)} if need else {}
        for spec, name, r in done:
            variant = name.split("-", 1)[1]
            row, column = spec.split("/")
            e = report["cells"][spec][str(seed)]
            gtc = table_cell(doc, row, "ground-truth", seed) or gt_runs[row]
            e["as labelled"] = 100 * table_cell(doc, row, column, seed)["map50"]
            e["ground truth"] = 100 * gtc["map50"]
            e[variant] = 100 * r["map50"]
            print(f"{spec} seed {seed}: {variant}: mAP@50 {100 * r['map50']:.2f}", flush=True)
    report["off_the_shelf"] = 100 * doc["off_the_shelf"]["map50"]
    write_json_atomic(out_dir / "label_oracle.json", report)
    lines = ["# Table I: what the pseudo-labels' false labels and missed objects cost", "",
             f"Cells of `{args.run}` fine-tuned again with repaired map labels (`python -m benchmarks.table1_label_oracle`; "
             "a diagnosis that looks at the explored frames' ground truth). Box mAP@50 (%) on the table's test set. "
             "*precise*: false labels dropped; *complete*: missed objects added from the ground truth. "
             "P / R: label precision / recall (class-aware, IoU 0.5) over the explore scenes. "
             f"Off-the-shelf detector: {report['off_the_shelf']:.2f}.", "",
             "| cell | seed | as labelled | precise | complete | ground truth | precise P / R | complete P / R |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for spec, seeds in report["cells"].items():
        for seed, e in seeds.items():
            q = e["label_quality"]
            lines.append(f"| {spec} | {seed} | {e['as labelled']:.2f} | {e['precise']:.2f} | {e['complete']:.2f} | {e['ground truth']:.2f} | "
                         f"{q['precise']['precision']:.2f} / {q['precise']['recall']:.2f} | "
                         f"{q['complete']['precision']:.2f} / {q['complete']['recall']:.2f} |")
    (out_dir / "label_oracle.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
