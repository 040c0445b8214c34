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
  frames are not trained on at all;
- what the labels teach against what the detector already does in that frame (its cached
  detections, score >= the label step's ``map_score_threshold``, best box IoU >= 0.5): a labelled
  true box is a *correction* when the label's class is right and the detector's is wrong or
  missing, a *corruption* when the label's class is wrong and the detector's is right; labels
  that overlap no true box (IoU < 0.5) are *false labels* (they train a false positive);
- how right the labels are by the map's own confidence: the labels binned by their ``score`` (the
  consistent probability of the label's class, ``p[c]``), each bin's share of labels with the
  true class (IoU >= 0.5), with another class on a true box, and on no true box; if the map's
  confidence told right labels from wrong ones, a threshold on it would be a label filter;
- what goes with a cell's mAP@50 across the row-seeds: Spearman's rank correlation of the cell's
  mAP@50 with each of these figures, the label precision and what the exploration collected
  (disagreement and explored area, from each log's ``explore/summary.json``), with every row's
  means.

Run (after the table)::

    .venv/bin/python -m benchmarks.table1_label_coverage --config benchmarks/table1_more_scenes.yaml \\
        --run benchmarks/results/table1_more_scenes

Writes ``RUN/label_coverage.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one thread per fine-tuning process, before torch loads

from benchmarks.common import open_run

from lookaround_cli.bench.table1 import Table1Run
from lookaround_cli.detection.cache import DetectionCache
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.labeling.config import LabelConfig
from lookaround_cli.evaluation.label_quality import box_iou_xywh
from lookaround_cli.io.atomic import write_bytes_atomic, write_json_atomic

FATES = ("labelled", "ignored", "background")
TEACH = ("label_correct", "corrections", "corruptions", "false_labels")
#: edges of the label-score bins (the consistent probability of the label's class)
SCORE_BINS = (0.0, 0.5, 0.7, 0.9, 1.0 + 1e-9)


def by_score(label_boxes: np.ndarray, label_cls: np.ndarray, scores: np.ndarray, gt_boxes: np.ndarray,
             gt_cls: np.ndarray) -> np.ndarray:
    """(len(SCORE_BINS) - 1, 3) int counts of one frame's labels per score bin: labels, right class
    (IoU >= 0.5 with a true box of its class), wrong class (IoU >= 0.5 with true boxes of other classes only)."""
    out = np.zeros((len(SCORE_BINS) - 1, 3), np.int64)
    if len(label_boxes) == 0:
        return out
    if len(gt_boxes):
        hit = box_iou_xywh(label_boxes, gt_boxes) >= 0.5
        right = (hit & (label_cls[:, None] == gt_cls[None])).any(axis=1)
        wrong = hit.any(axis=1) & ~right
    else:
        right = wrong = np.zeros(len(label_boxes), bool)
    b = np.clip(np.digitize(scores, SCORE_BINS) - 1, 0, len(SCORE_BINS) - 2)
    np.add.at(out[:, 0], b, 1)
    np.add.at(out[:, 1], b, right.astype(np.int64))
    np.add.at(out[:, 2], b, wrong.astype(np.int64))
    return out


def inside(boxes: np.ndarray, regions: np.ndarray, iof: float) -> np.ndarray:
    """(N,) whether each xywh box lies inside some xywh region by at least ``iof`` of its own area
    (the fine-tuning's own rule, :func:`lookaround_cli.detection.ignore.inside_ignore`)."""
    import torch

    from lookaround_cli.detection.ignore import inside_ignore

    def xyxy(b: np.ndarray) -> torch.Tensor:
        t = torch.as_tensor(np.asarray(b, np.float64).reshape(-1, 4))
        return torch.cat([t[:, :2], t[:, :2] + t[:, 2:]], dim=1)

    return inside_ignore(xyxy(boxes), xyxy(regions), iof).numpy()


def detector_views(data_dir: Path, cache: str, threshold: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``rgb file name -> (xywh boxes (N, 4) px, classes (N,))`` of the cached detections scoring >= ``threshold``."""
    ds = Dataset(data_dir)
    names = [r.rgb for r in ds.records]
    out = {}
    for i, det in enumerate(DetectionCache.open(ds, cache)):
        keep = det.scores >= threshold
        b = np.asarray(det.boxes, float).reshape(-1, 4)[keep]
        out[names[i]] = (np.concatenate([b[:, :2], b[:, 2:] - b[:, :2]], axis=1), det.labels[keep])
    return out


def _class_of_best(gb: np.ndarray, boxes: np.ndarray, classes: np.ndarray) -> np.ndarray:
    """(G,) the class of each true box's best-overlapping box when its IoU >= 0.5, else -1."""
    if len(boxes) == 0:
        return np.full(len(gb), -1)
    iou = box_iou_xywh(gb, boxes)
    best = iou.argmax(axis=1)
    return np.where(iou.max(axis=1) >= 0.5, np.asarray(classes)[best], -1)


def coverage(data_dir: Path, column: str, iof: float, cache: str, threshold: float) -> dict[str, Any]:
    """The counts of one explored dataset (see the module docstring)."""
    det = detector_views(data_dir, cache, threshold)
    gt = json.loads((data_dir / "annotations" / "ground_truth.json").read_text())
    lab = json.loads((data_dir / "labels" / f"{column}.json").read_text())
    # label files number their images themselves: match them to the ground truth by file name
    gid = {im["file_name"]: im["id"] for im in gt["images"]}
    to_gt = {im["id"]: gid[im["file_name"]] for im in lab["images"]}
    gname = {im["id"]: im["file_name"] for im in gt["images"]}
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
        gcls = np.array([a["category_id"] for a in objs])
        lab_cls = _class_of_best(gb, np.array([a["bbox"] for a in labels[img]], float),
                                 np.array([a["category_id"] for a in labels[img]]))
        det_cls = _class_of_best(gb, *det[gname[img]])
        right, det_right = lab_hit & (lab_cls == gcls), det_cls == gcls
        c["label_correct"] += int(right.sum())
        c["corrections"] += int((right & ~det_right).sum())
        c["corruptions"] += int((lab_hit & ~right & det_right).sum())
        lb = np.array([a["bbox"] for a in labels[img]], float)
        c["false_labels"] += int((box_iou_xywh(lb, gb).max(axis=1) < 0.5).sum())
    conf = np.zeros((len(SCORE_BINS) - 1, 3), np.int64)
    for img, ls in labels.items():
        if img not in boxes:
            c["false_labels"] += len(ls)
        objs = boxes.get(img, [])
        conf += by_score(np.array([a["bbox"] for a in ls], float).reshape(-1, 4),
                         np.array([a["category_id"] for a in ls]), np.array([a.get("score", 1.0) for a in ls], float),
                         np.array([a["bbox"] for a in objs], float).reshape(-1, 4),
                         np.array([a["category_id"] for a in objs]))
    return {"frames": len(gt["images"]), "frames_trained": sum(1 for v in labels.values() if v),
            "labels": sum(len(v) for v in labels.values()), "label_instances": len(instances),
            "objects": len({a.get("instance_id") for a in gt["annotations"] if not a.get("iscrowd")}),
            **{k: int(c[k]) for k in (*FATES, "skipped", *TEACH)}, "by_score": conf.tolist()}


def row_seed(run: Table1Run, row: str, seed: int, column: str, iof: float, cache: str,
             threshold: float) -> dict[str, Any] | None:
    """The counts of one row and seed, summed over the explore scenes (None when it was not explored)."""
    parts = []
    for scene in run.cfg.explore_scenes:
        d = run.data_dir(row, seed, scene)
        if not (d / "labels" / f"{column}.json").is_file():
            return None
        parts.append(coverage(d, column, iof, cache, threshold))
        summary = json.loads((run.log_dir(row, seed, scene) / "explore" / "summary.json").read_text())
        parts[-1].update(disagreement=float(summary["disagreement"]), explored_m2=float(summary["explored_m2"]))
    out = {k: sum(p[k] for p in parts) for k in parts[0] if k != "by_score"}
    out["by_score"] = np.sum([p["by_score"] for p in parts], axis=0).tolist()
    return out


#: the per row-seed figures whose rank correlation with the cell's mAP@50 the report gives
PREDICTORS = ("disagreement", "explored_m2", "objects", "labels", "label_correct", "corrections", "corruptions",
              "false_labels", "precision")


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's rank correlation of two (N,) arrays (average ranks for ties)."""
    from scipy.stats import spearmanr

    return float(spearmanr(x, y).statistic)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, required=True, help="the table1 config the run was made with")
    ap.add_argument("--run", type=Path, required=True, help="a finished table1 output folder (with its rows/)")
    ap.add_argument("--column", default="reconciliation", help="the map-label column to read")
    ap.add_argument("--detections", default="offtheshelf", help="the explored frames' detection cache")
    args = ap.parse_args()
    run = open_run(args.config, args.run)
    iof = run.cfg.finetune.get("ignore_iof", 0.5)
    threshold = float(run.cfg.label.get("map_score_threshold", LabelConfig().map_score_threshold))
    table1 = json.loads((args.run / "table1.json").read_text())
    maps = {(c["row"], c["seed"]): 100 * c["map50"] for c in table1["cells"] if c["column"] == args.column}
    out = []
    for r in run.cfg.rows:
        for s in run.cfg.seeds:
            st = row_seed(run, r.name, s, args.column, iof, args.detections, threshold)
            if st is not None:
                out.append({"row": r.name, "seed": s, "map50": maps.get((r.name, s)), **st})
                print(f"{r.name} seed {s}: {st}", flush=True)
    if not out:
        raise SystemExit(f"error: {args.run}/rows holds no explored frames with {args.column} labels (the "
                         "explored data is not committed: run the table first)")
    lines = [f"# What the {args.column} cells train on", "",
             f"Run `{args.run}` (`{args.config}`), labels of the `{args.column}` column, pooled over the explore "
             f"scenes. True objects in trained frames (frames with a label): labelled (a label overlaps with box IoU "
             f">= 0.5), ignored (inside an ignore region, intersection over the object's box >= {iof}) or trained as "
             "background; *skipped*: true boxes in frames without a label (not trained on). Objects: distinct true "
             "objects in the row's frames; instances: distinct map instances the labels come from. "
             "What the labels teach: *right class* (labelled true boxes whose label has the true class); "
             f"against the detector's own detections in the same frame (`{args.detections}`, score >= {threshold}, "
             "best IoU >= 0.5): *corrections* (label right, detector wrong or missing), *corruptions* (label wrong, "
             "detector right); *false labels*: labels on no true box (IoU < 0.5). "
             "`python -m benchmarks.table1_label_coverage` (its docstring gives the command).", "",
             "| row | seed | cell mAP@50 | frames trained | labels | instances | objects | labelled | ignored | background "
             "| skipped | right class | corrections | corruptions | false labels |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for o in out:
        m = "-" if o["map50"] is None else f"{o['map50']:.2f}"
        lines.append(f"| {o['row']} | {o['seed']} | {m} | {o['frames_trained']} / {o['frames']} | {o['labels']} | "
                     f"{o['label_instances']} | {o['objects']} | {o['labelled']} | {o['ignored']} | {o['background']} "
                     f"| {o['skipped']} | {o['label_correct']} | {o['corrections']} | {o['corruptions']} | {o['false_labels']} |")
    for o in out:
        o["precision"] = o["label_correct"] / max(o["labels"], 1)
    scored = [o for o in out if o["map50"] is not None]
    corr = {}
    if len(scored) >= 4:
        y = np.array([o["map50"] for o in scored])
        corr = {k: spearman(np.array([o[k] for o in scored], float), y) for k in PREDICTORS}
        lines += ["", f"What goes with a cell's mAP@50: Spearman rank correlation over the {len(scored)} row-seeds "
                  "(disagreement: the sum of the online top-down disagreement map, nats x 5 cm cells, and explored m²: "
                  "both summed over the explore scenes; precision: right-class labels / labels).", "",
                  "| figure | " + " | ".join(k.replace("_", " ") for k in PREDICTORS) + " |",
                  "|---|" + "---:|" * len(PREDICTORS),
                  "| Spearman rho with mAP@50 | " + " | ".join(f"{corr[k]:+.2f}" for k in PREDICTORS) + " |", "",
                  "| row | " + " | ".join(k.replace("_", " ") for k in PREDICTORS) + " |",
                  "|---|" + "---:|" * len(PREDICTORS)]
        for r in dict.fromkeys(o["row"] for o in scored):
            mine = [o for o in scored if o["row"] == r]
            lines.append(f"| {r} (mean of {len(mine)}) | " + " | ".join(
                f"{np.mean([o[k] for o in mine]):.{2 if k == 'precision' else 0}f}" for k in PREDICTORS) + " |")
    edges = [f"{a:.1f}-{min(b, 1.0):.1f}" for a, b in zip(SCORE_BINS[:-1], SCORE_BINS[1:])]
    lines += ["", "How right the labels are by their score (the consistent probability of the label's class), pooled "
              "over each row's seeds: labels in the bin, and the shares with the true class / another class on a true "
              "box / on no true box (IoU 0.5).", "",
              "| row | " + " | ".join(f"score {e}" for e in edges) + " |", "|---|" + "---:|" * len(edges)]
    for r in [*dict.fromkeys(o["row"] for o in out), "all rows"]:
        m = np.sum([o["by_score"] for o in out if r in (o["row"], "all rows")], axis=0)
        cells = [f"{n}: {rt / n:.0%} / {w / n:.0%} / {(n - rt - w) / n:.0%}" if n else "0" for n, rt, w in m]
        lines.append(f"| {r} | " + " | ".join(cells) + " |")
    write_json_atomic(args.run / "label_coverage.json", {"run": str(args.run), "config": str(args.config),
                                                         "column": args.column, "ignore_iof": iof,
                                                         "detections": args.detections, "score_threshold": threshold,
                                                         "score_bins": list(SCORE_BINS),
                                                         "rows": out, "spearman_with_map50": corr})
    write_bytes_atomic(args.run / "label_coverage.md", ("\n".join(lines) + "\n").encode())
    print(f"wrote {args.run / 'label_coverage.md'}")


if __name__ == "__main__":
    main()
