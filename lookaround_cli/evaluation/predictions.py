"""Detections -> COCO results in a ground truth's image and category ids."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.detection.class_map import normalise_name
from lookaround_cli.errors import InputError


def image_ids_by_file(gt: dict) -> dict[str, int]:
    """``file_name`` -> image id of a COCO dict."""
    return {str(im["file_name"]): int(im["id"]) for im in gt.get("images", []) if "file_name" in im}


def frame_image_ids(rgb_paths: list[str], gt: dict) -> list[int | None]:
    """The ground-truth image id of each frame (matched by the frame's relative colour path)."""
    by_file = image_ids_by_file(gt)
    return [by_file.get(p) for p in rgb_paths]


def detections_to_results(detections: Iterable[tuple[int | None, np.ndarray, np.ndarray, np.ndarray]],
                          class_names: list[str] | tuple[str, ...], gt: dict) -> list[dict[str, Any]]:
    """COCO results from per-frame ``(image_id, boxes_xyxy, scores, labels)``.

    Frames without an image id (not in the ground truth) are skipped. Labels ``1..K`` index
    ``class_names``; they are matched to the ground truth's categories by name, and a name the
    ground truth lacks is kept with ``category_id`` -1 and its ``category_name`` so that the
    evaluation reports it.

    Raises:
        InputError: no class name matches the ground truth at all.
    """
    by_name = {normalise_name(c["name"]): int(c["id"]) for c in gt["categories"]}
    cat_of = [-1] + [by_name.get(normalise_name(n), -1) for n in class_names]
    if class_names and all(c == -1 for c in cat_of[1:]):
        raise InputError(f"none of the detector's classes ({', '.join(class_names)}) is a ground-truth category "
                         f"({', '.join(c['name'] for c in gt['categories'])})")
    out: list[dict[str, Any]] = []
    for img_id, boxes, scores, labels in detections:
        if img_id is None:
            continue
        for b, s, lab in zip(np.asarray(boxes, np.float64).reshape(-1, 4), np.asarray(scores), np.asarray(labels)):
            out.append({"image_id": int(img_id), "category_id": int(cat_of[int(lab)]),
                        "category_name": str(class_names[int(lab) - 1]),
                        "bbox": [float(b[0]), float(b[1]), float(b[2] - b[0]), float(b[3] - b[1])], "score": float(s)})
    return out


def frames_to_results(frames: Iterable[FrameDetections], image_ids: list[int | None],
                      class_names: list[str] | tuple[str, ...], gt: dict) -> list[dict[str, Any]]:
    """:func:`detections_to_results` for a sequence of :class:`FrameDetections`."""
    def gen():
        for img, fd in zip(image_ids, frames):
            boxes = fd.boxes if fd.boxes is not None else np.zeros((len(fd), 4), np.float32)
            yield img, boxes, fd.scores, fd.labels

    return detections_to_results(gen(), class_names, gt)
