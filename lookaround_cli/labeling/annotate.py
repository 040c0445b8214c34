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
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lookaround_cli.io import coco as coco_io
from lookaround_cli.labeling.projection import FrameProjection
from lookaround_cli.labeling.rle import label_image_rles
from lookaround_cli.mapping.detections import FrameDetections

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
    out = []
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
