"""What a finished Table I run's label-free cells train on: frames, objects, and what happens to each object.

A diagnosis, not a method (it reads the simulator's ground truth of the explored frames, which no
label-free cell sees). For every row and seed of a run, pooled over its explore scenes, with the
map labels of one column (``reconciliation`` by default):

- frames trained (frames with at least one label: the table fine-tunes with ``skip_unlabelled``)
  and the distinct map instances the labels come from;
- the distinct true objects the row's frames show (the ceiling's material);
- every true object box in a trained frame is either *labelled* (a label of any class overlaps it
  with box IoU >= 0.5), *ignored* (it lies inside an ignore region: intersection over its own
  area >= the fine-tuning's ``ignore_iof``), or trained as *background*; true boxes in skipped
  frames are not trained on at all.

Run (after the table)::

    .venv/bin/python benchmarks/table1_label_coverage.py --config benchmarks/table1_more_scenes.yaml \\
        --run benchmarks/results/table1_more_scenes

Writes ``RUN/label_coverage.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from table1_rerun import open_run  # noqa: E402  (puts the checkout on sys.path)

from lookaround_cli.bench.table1 import Table1Run  # noqa: E402
from lookaround_cli.evaluation.label_quality import box_iou_xywh  # noqa: E402
from lookaround_cli.io.atomic import write_bytes_atomic, write_json_atomic  # noqa: E402

FATES = ("labelled", "ignored", "background")


def inside(boxes: np.ndarray, regions: np.ndarray, iof: float) -> np.ndarray:
    """(N,) whether each xywh box lies inside some xywh region by at least ``iof`` of its own area
    (the fine-tuning's own rule, :func:`lookaround_cli.detection.ignore.inside_ignore`)."""
    import torch

    from lookaround_cli.detection.ignore import inside_ignore

    def xyxy(b: np.ndarray) -> torch.Tensor:
        t = torch.as_tensor(np.asarray(b, np.float64).reshape(-1, 4))
        return torch.cat([t[:, :2], t[:, :2] + t[:, 2:]], dim=1)

    return inside_ignore(xyxy(boxes), xyxy(regions), iof).numpy()


def coverage(data_dir: Path, column: str, iof: float) -> dict[str, Any]:
    """The counts of one explored dataset (see the module docstring)."""
    gt = json.loads((data_dir / "annotations" / "ground_truth.json").read_text())
    lab = json.loads((data_dir / "labels" / f"{column}.json").read_text())
    # label files number their images themselves: match them to the ground truth by file name
    gid = {im["file_name"]: im["id"] for im in gt["images"]}
    to_gt = {im["id"]: gid[im["file_name"]] for im in lab["images"]}
    boxes: dict[int, list] = {}
    for a in gt["annotations"]:
        if not a.get("iscrowd"):
            boxes.setdefault(a["image_id"], []).append(a)
    labels: dict[int, list] = {}
    ignore: dict[int, list] = {}
    for a in lab["annotations"]:
        (ignore if a.get("iscrowd") else labels).setdefault(to_gt[a["image_id"]], []).append(a)
    c: Counter = Counter()
    instances = {a.get("instance_id") for v in labels.values() for a in v}
    for img, objs in boxes.items():
        gb = np.array([a["bbox"] for a in objs], float)
        if not labels.get(img):
            c["skipped"] += len(objs)
            continue
        lab_hit = box_iou_xywh(gb, [a["bbox"] for a in labels[img]]).max(axis=1) >= 0.5
        ign = inside(gb, np.array([a["bbox"] for a in ignore.get(img, [])], float), iof) & ~lab_hit
        c["labelled"] += int(lab_hit.sum())
        c["ignored"] += int(ign.sum())
        c["background"] += int((~lab_hit & ~ign).sum())
    return {"frames": len(gt["images"]), "frames_trained": sum(1 for v in labels.values() if v),
            "labels": sum(len(v) for v in labels.values()), "label_instances": len(instances),
            "objects": len({a.get("instance_id") for a in gt["annotations"] if not a.get("iscrowd")}),
            **{k: int(c[k]) for k in (*FATES, "skipped")}}


def row_seed(run: Table1Run, row: str, seed: int, column: str, iof: float) -> dict[str, Any] | None:
    """The counts of one row and seed, summed over the explore scenes (None when it was not explored)."""
    parts = []
    for scene in run.cfg.explore_scenes:
        d = run.data_dir(row, seed, scene)
        if not (d / "labels" / f"{column}.json").is_file():
            return None
        parts.append(coverage(d, column, iof))
    return {k: sum(p[k] for p in parts) for k in parts[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, required=True, help="the table1 config the run was made with")
    ap.add_argument("--run", type=Path, required=True, help="a finished table1 output folder (with its rows/)")
    ap.add_argument("--column", default="reconciliation", help="the map-label column to read")
    args = ap.parse_args()
    run = open_run(args.config, args.run)
    iof = run.cfg.finetune.get("ignore_iof", 0.5)
    table1 = json.loads((args.run / "table1.json").read_text())
    maps = {(c["row"], c["seed"]): 100 * c["map50"] for c in table1["cells"] if c["column"] == args.column}
    out = []
    for r in run.cfg.rows:
        for s in run.cfg.seeds:
            st = row_seed(run, r.name, s, args.column, iof)
            if st is not None:
                out.append({"row": r.name, "seed": s, "map50": maps.get((r.name, s)), **st})
                print(f"{r.name} seed {s}: {st}", flush=True)
    lines = [f"# What the {args.column} cells train on", "",
             f"Run `{args.run}` (`{args.config}`), labels of the `{args.column}` column, pooled over the explore "
             f"scenes. True objects in trained frames (frames with a label): labelled (a label overlaps with box IoU "
             f">= 0.5), ignored (inside an ignore region, intersection over the object's box >= {iof}) or trained as "
             "background; *skipped*: true boxes in frames without a label (not trained on). Objects: distinct true "
             "objects in the row's frames; instances: distinct map instances the labels come from. "
             "`python benchmarks/table1_label_coverage.py` (its docstring gives the command).", "",
             "| row | seed | cell mAP@50 | frames trained | labels | instances | objects | labelled | ignored | background | skipped |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for o in out:
        m = "-" if o["map50"] is None else f"{o['map50']:.2f}"
        lines.append(f"| {o['row']} | {o['seed']} | {m} | {o['frames_trained']} / {o['frames']} | {o['labels']} | "
                     f"{o['label_instances']} | {o['objects']} | {o['labelled']} | {o['ignored']} | {o['background']} | {o['skipped']} |")
    write_json_atomic(args.run / "label_coverage.json", {"run": str(args.run), "config": str(args.config),
                                                         "column": args.column, "ignore_iof": iof, "rows": out})
    write_bytes_atomic(args.run / "label_coverage.md", ("\n".join(lines) + "\n").encode())
    print(f"wrote {args.run / 'label_coverage.md'}")


if __name__ == "__main__":
    main()
