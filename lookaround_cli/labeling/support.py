"""View support of 3D instances: how often the detector agrees that an instance is there.

Every detection in the map leaves voxels, so the map holds the detector's one-off mistakes and
the parts of masks that bled onto the floor or a wall next to the objects they belong to. Projected, such an
instance labels every frame it is visible in, many more frames than the detector was wrong in.
An object the detector really sees is detected in a good share of the views that show it.

An instance's *view support* is the fraction of the frames it is projected into (a pseudo-label
of at least ``min_area``) in which some detection that went into the map, of any class, overlaps
its projected box with IoU >= ``iou``. The classes are left to the map: disagreeing classes are
what the map reconciles, while a detection of any class says that an object is there. Instances
with a support below ``LabelConfig.min_view_support`` are dropped before the labels are written.
"""

from __future__ import annotations

import numpy as np

from lookaround_cli.evaluation.label_quality import box_iou_xywh


class ViewSupport:
    """Per-instance counts of labelled frames and supported frames, frame by frame.

    Args:
        num_instances: U, the instances of the map (rows of its :class:`Instances`).
        iou: box IoU at which a detection supports a projection.
    """

    def __init__(self, num_instances: int, iou: float = 0.3) -> None:
        self.iou = float(iou)
        self.views = np.zeros(num_instances, np.int64)
        self.supported = np.zeros(num_instances, np.int64)

    def add_frame(self, ids: np.ndarray, boxes: np.ndarray, det_boxes: np.ndarray) -> None:
        """Count one frame.

        Args:
            ids: (N,) int64 instances projected into the frame (map rows).
            boxes: (N, 4) their projected boxes ``x, y, w, h`` (px).
            det_boxes: (D, 4) boxes ``x, y, w, h`` (px) of the frame's detections that went into the map.
        """
        ids = np.asarray(ids, np.int64)
        if ids.size == 0:
            return
        np.add.at(self.views, ids, 1)
        if len(det_boxes):
            hit = (box_iou_xywh(boxes, det_boxes) >= self.iou).any(axis=1)
            np.add.at(self.supported, ids[hit], 1)

    def ratio(self) -> np.ndarray:
        """(U,) float64 supported / labelled frames (0 for an instance never labelled)."""
        return np.where(self.views > 0, self.supported / np.maximum(self.views, 1), 0.0)

    def keep(self, min_ratio: float) -> np.ndarray:
        """(U,) bool: instances whose support is at least ``min_ratio``; never-labelled ones are
        kept (they make no label either way).
        """
        return (self.views == 0) | (self.ratio() >= min_ratio)


__all__ = ["ViewSupport"]
