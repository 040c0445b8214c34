"""Precision and recall of pseudo-labels against ground truth at a box IoU threshold.

A label is a true positive when it is matched to a ground-truth box of the same class with
IoU >= ``iou`` (greedy, labels by descending score, each ground truth matched at most once, the
unmatched ground truth of highest IoU first). Crowd ground truth is ignored. The class-agnostic
numbers ignore classes (how well labels *localise* objects).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lookaround_cli.evaluation.coco_eval import check_ground_truth, prepare_predictions, read_coco


def box_iou_xywh(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) IoU of xywh boxes."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    ax1, ay1 = a[:, 0] + a[:, 2], a[:, 1] + a[:, 3]
    bx1, by1 = b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]
    iw = np.clip(np.minimum(ax1[:, None], bx1[None]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(ay1[:, None], by1[None]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = iw * ih
    union = (a[:, 2] * a[:, 3])[:, None] + (b[:, 2] * b[:, 3])[None] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


@dataclass
class PRCounts:
    """True positives, labels and ground truth, with precision/recall (None when undefined)."""

    tp: int = 0
    labels: int = 0
    gt: int = 0

    @property
    def precision(self) -> float | None:
        return self.tp / self.labels if self.labels else None

    @property
    def recall(self) -> float | None:
        return self.tp / self.gt if self.gt else None

    def to_dict(self) -> dict[str, Any]:
        return {"tp": self.tp, "labels": self.labels, "gt": self.gt, "precision": self.precision, "recall": self.recall}


@dataclass
class LabelQuality:
    """Pseudo-label quality.

    Attributes:
        iou: the IoU threshold.
        overall: class-aware counts over all classes.
        class_agnostic: counts when any class may match any class.
        per_class: class name -> class-aware counts.
        notes: remarks about the inputs.
    """

    iou: float
    overall: PRCounts
    class_agnostic: PRCounts
    per_class: dict[str, PRCounts]
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"iou": self.iou, "overall": self.overall.to_dict(), "class_agnostic": self.class_agnostic.to_dict(),
                "per_class": {k: v.to_dict() for k, v in self.per_class.items()}, "notes": list(self.notes)}


def greedy_match(lab_boxes: np.ndarray, lab_scores: np.ndarray, gt_boxes: np.ndarray, thr: float) -> list[tuple[int, int]]:
    """The module's matching rule: labels by descending score, each to the free ground truth of highest IoU.

    Args:
        lab_boxes: (N, 4) xywh label boxes (px).
        lab_scores: (N,) label scores (the order of matching).
        gt_boxes: (M, 4) xywh ground-truth boxes (px).
        thr: IoU a match needs.

    Returns:
        ``(label index, ground-truth index)`` pairs, each index at most once.
    """
    if len(lab_boxes) == 0 or len(gt_boxes) == 0:
        return []
    iou = box_iou_xywh(lab_boxes, gt_boxes)
    used = np.zeros(len(gt_boxes), bool)
    pairs = []
    for i in np.argsort(-np.asarray(lab_scores, np.float64), kind="mergesort"):
        cand = np.where(~used & (iou[i] >= thr))[0]
        if cand.size:
            j = int(cand[np.argmax(iou[i, cand])])
            used[j] = True
            pairs.append((int(i), j))
    return pairs


def _match(lab_boxes: np.ndarray, lab_scores: np.ndarray, gt_boxes: np.ndarray, thr: float) -> int:
    return len(greedy_match(lab_boxes, lab_scores, gt_boxes, thr))


def label_quality(gt: Any, labels: Any, iou: float = 0.5) -> LabelQuality:
    """Precision/recall of ``labels`` (COCO dataset dict or results list) against ``gt``.

    Args:
        gt: ground truth (path or dict).
        labels: the labels (path, COCO dict, or results list).
        iou: IoU threshold (0.5).
    """
    gt = check_ground_truth(read_coco(gt, "ground truth"))
    prep = prepare_predictions(gt, read_coco(labels, "labels"))
    names = {int(c["id"]): str(c["name"]) for c in gt["categories"]}
    per_class = {n: PRCounts() for n in names.values()}
    overall, agnostic = PRCounts(), PRCounts()
    gts: dict[int, list[dict]] = {}
    for a in gt["annotations"]:
        if not a.get("iscrowd", 0):
            gts.setdefault(int(a["image_id"]), []).append(a)
    labs: dict[int, list[dict]] = {}
    for r in prep.results:
        labs.setdefault(int(r["image_id"]), []).append(r)
    for img in {int(im["id"]) for im in gt["images"]}:
        g, l_ = gts.get(img, []), labs.get(img, [])
        gb = np.array([a["bbox"] for a in g], np.float64).reshape(-1, 4)
        gc = np.array([int(a["category_id"]) for a in g], np.int64)
        lb = np.array([r["bbox"] for r in l_], np.float64).reshape(-1, 4)
        lc = np.array([int(r["category_id"]) for r in l_], np.int64)
        ls = np.array([r["score"] for r in l_], np.float64)
        agnostic.tp += _match(lb, ls, gb, iou)
        agnostic.labels += len(l_)
        agnostic.gt += len(g)
        for cid, name in names.items():
            lm, gm = lc == cid, gc == cid
            tp = _match(lb[lm], ls[lm], gb[gm], iou)
            pc = per_class[name]
            pc.tp += tp
            pc.labels += int(lm.sum())
            pc.gt += int(gm.sum())
    for pc in per_class.values():
        overall.tp += pc.tp
        overall.labels += pc.labels
        overall.gt += pc.gt
    return LabelQuality(iou, overall, agnostic, per_class, list(prep.notes))
