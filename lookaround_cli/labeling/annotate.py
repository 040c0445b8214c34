"""COCO annotations of the three labelling methods (DESIGN.md "Pseudo-labels").

Every annotation has ``bbox`` (xywh, the mask's tight box), ``segmentation`` (compressed RLE),
``area`` (mask pixels), ``iscrowd: 0``, ``category_id`` (1..K), ``instance_id`` (unique in the
dataset), ``class_probs`` (K+1 floats, background first, summing to 1) and ``score``:

- ``reconciliation``: class = the instance's voxel class; ``class_probs`` = the instance's
  consistent probabilities (mean of its observations; the soft target); ``score`` = that
  vector's entry of the class.
- ``seal``: the same masks, boxes, classes, instance ids and score, ``class_probs`` one-hot on the
  class (hard labels only: SEAL's perception has no soft targets).
- ``self-training``: one annotation per detection with ``score >= threshold``, its own mask,
  label and score, ``class_probs`` one-hot on the label, and a fresh ``instance_id`` each (no
  association across views).

Ignore regions (:func:`ignore_annotations`) are crowd annotations: ``iscrowd: 1``, the box as
``bbox`` and as a polygon ``segmentation``, the detection's ``category_id`` and ``score``, and
``ignore_region: true``; no ``instance_id`` or ``class_probs``. They are not labels.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.io import coco as coco_io
from lookaround_cli.labeling.projection import FrameProjection
from lookaround_cli.labeling.rle import label_image_rles

#: Decimal places of ``class_probs`` and ``score`` in the JSON.
PROB_DECIMALS = 6


def _probs(row: np.ndarray) -> list[float]:
    return [round(float(x), PROB_DECIMALS) for x in row]


def one_hot(label: int, channels: int) -> list[float]:
    """A one-hot K+1 vector as JSON floats."""
    v = [0.0] * channels
    v[int(label)] = 1.0
    return v


def projection_annotations(proj: FrameProjection, classes: np.ndarray, mean_probs: np.ndarray, instance_ids: np.ndarray,
                           image_id: int, first_ann_id: int, soft: bool) -> list[dict[str, Any]]:
    """Annotations of the instances projected into one frame.

    Args:
        proj: the frame's projection.
        classes: (U,) instance classes 1..K of the map.
        mean_probs: (U, K+1) consistent probabilities.
        instance_ids: (U,) dataset-wide instance ids.
        image_id: the frame's COCO image id.
        first_ann_id: id of the first annotation.
        soft: ``class_probs`` = the consistent probabilities (reconciliation), else one-hot (seal).

    Returns:
        One annotation per kept projection, in instance order.
    """
    if len(proj) == 0:
        return []
    rles = proj.rles
    out = []
    C = mean_probs.shape[1]
    for j, u in enumerate(proj.ids.tolist()):
        c = int(classes[u])
        p = mean_probs[u]
        out.append({
            "id": first_ann_id + j, "image_id": int(image_id), "category_id": c, "iscrowd": 0,
            "bbox": [float(x) for x in proj.boxes[j]], "area": float(proj.areas[j]), "segmentation": rles[j],
            "instance_id": int(instance_ids[u]), "class_probs": _probs(p) if soft else one_hot(c, C),
            "score": round(float(p[c]), PROB_DECIMALS),
        })
    return out


def detection_annotations(dets: FrameDetections, threshold: float, image_id: int, first_ann_id: int,
                          first_instance_id: int) -> list[dict[str, Any]]:
    """Self-training annotations: the detections with ``score >= threshold`` (non-empty masks).

    Args:
        dets: the frame's detections.
        threshold: score threshold.
        image_id: the frame's COCO image id.
        first_ann_id: id of the first annotation.
        first_instance_id: instance id of the first annotation (then consecutive).
    """
    out: list[dict[str, Any]] = []
    C = dets.class_probs.shape[1]
    for n in np.flatnonzero(dets.scores >= threshold).tolist():
        m = dets.masks[n]
        area = int(np.count_nonzero(m))
        if area == 0:
            continue
        k = len(out)
        lab = int(dets.labels[n])
        out.append({
            "id": first_ann_id + k, "image_id": int(image_id), "category_id": lab, "iscrowd": 0,
            "bbox": coco_io.bbox_from_mask(m), "area": float(area), "segmentation": label_image_rles(m.view(np.int8), np.array([1]))[0],
            "instance_id": first_instance_id + k, "class_probs": one_hot(lab, C),
            "score": round(float(dets.scores[n]), PROB_DECIMALS),
        })
    return out


def ignore_annotations(boxes: np.ndarray, labels: np.ndarray, scores: np.ndarray, label_boxes: np.ndarray,
                       image_id: int, first_ann_id: int, max_iou: float = 0.5,
                       instance_ids: np.ndarray | None = None) -> list[dict[str, Any]]:
    """Crowd annotations (ignore regions) for one frame's unsure detections (or demoted instances).

    Args:
        boxes: (N, 4) xywh px boxes of the detections below the method's threshold.
        labels: (N,) their classes (1..K).
        scores: (N,) their scores.
        label_boxes: (L, 4) xywh px boxes of the frame's labels; a detection overlapping one of
            them with IoU >= ``max_iou`` is already labelled and gets no region.
        image_id: the frame's COCO image id.
        first_ann_id: id of the first annotation.
        max_iou: see ``label_boxes``.
        instance_ids: (N,) map instance ids; a box with an id > 0 is a map instance below
            ``min_label_score`` (not a detection), and its region records it as ``from_instance``.
    """
    from lookaround_cli.evaluation.label_quality import box_iou_xywh

    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    keep = np.ones(len(boxes), bool)
    if len(boxes) and len(label_boxes):
        keep = box_iou_xywh(boxes, label_boxes).max(axis=1) < max_iou
    out: list[dict[str, Any]] = []
    for n in np.flatnonzero(keep & (boxes[:, 2] > 0) & (boxes[:, 3] > 0)).tolist():
        x, y, w, h = (round(float(v), 2) for v in boxes[n])
        out.append({
            "id": first_ann_id + len(out), "image_id": int(image_id), "category_id": int(labels[n]), "iscrowd": 1,
            "ignore_region": True, "bbox": [x, y, w, h], "area": float(w * h),
            "segmentation": [[x, y, x + w, y, x + w, y + h, x, y + h]],
            "score": round(float(scores[n]), PROB_DECIMALS),
        })
        if instance_ids is not None and instance_ids[n] > 0:
            out[-1]["from_instance"] = int(instance_ids[n])
    return out
