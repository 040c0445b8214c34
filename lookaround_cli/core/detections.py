"""Per-frame detections: the detector's output contract, read by the map, the labeller and the policy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PROB_SUM_TOL = 1e-3


@dataclass
class FrameDetections:
    """The instance detections of one frame.

    Attributes:
        masks: (N, H, W) bool instance masks, registered to the frame's depth.
        class_probs: (N, K+1) float32 class-probability rows (background first), each summing to 1.
        scores: (N,) float32 detection scores (for a softmax head: ``class_probs[n, labels[n]]``).
        labels: (N,) int64 predicted classes in ``1..K``.
        boxes: optional (N, 4) float32 boxes ``x0, y0, x1, y1`` (px, inclusive-exclusive).
        features: optional (N, D) float32 per-detection features (e.g. box-head embeddings).
    """

    masks: np.ndarray
    class_probs: np.ndarray
    scores: np.ndarray
    labels: np.ndarray
    boxes: np.ndarray | None = None
    features: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.masks = np.asarray(self.masks, dtype=bool)
        self.class_probs = np.asarray(self.class_probs, dtype=np.float32)
        self.scores = np.asarray(self.scores, dtype=np.float32).reshape(-1)
        self.labels = np.asarray(self.labels, dtype=np.int64).reshape(-1)
        if self.masks.ndim != 3:
            raise ValueError(f"masks must be (N, H, W), got shape {self.masks.shape}")
        n = self.masks.shape[0]
        if self.class_probs.ndim != 2 or self.class_probs.shape[0] != n or self.class_probs.shape[1] < 2:
            raise ValueError(f"class_probs must be (N={n}, K+1>=2), got shape {self.class_probs.shape}")
        if self.scores.shape != (n,) or self.labels.shape != (n,):
            raise ValueError(f"scores and labels must be ({n},), got {self.scores.shape} and {self.labels.shape}")
        if n:
            if not np.all(np.isfinite(self.class_probs)) or self.class_probs.min() < 0:
                raise ValueError("class_probs must be finite and non-negative")
            err = np.abs(self.class_probs.sum(axis=1, dtype=np.float64) - 1.0).max()
            if err > PROB_SUM_TOL:
                raise ValueError(f"class_probs rows must sum to 1 (worst row is off by {err:.3g})")
            if self.labels.min() < 1 or self.labels.max() >= self.class_probs.shape[1]:
                raise ValueError(f"labels must be in 1..{self.class_probs.shape[1] - 1}, got {self.labels.min()}..{self.labels.max()}")
        if self.boxes is not None:
            self.boxes = np.asarray(self.boxes, dtype=np.float32)
            if self.boxes.shape != (n, 4):
                raise ValueError(f"boxes must be ({n}, 4), got {self.boxes.shape}")
        if self.features is not None:
            self.features = np.asarray(self.features, dtype=np.float32)
            if self.features.ndim != 2 or self.features.shape[0] != n:
                raise ValueError(f"features must be ({n}, D), got {self.features.shape}")

    def __len__(self) -> int:
        return int(self.masks.shape[0])

    @property
    def num_classes(self) -> int:
        """K, the number of object classes (class_probs has K+1 columns)."""
        return int(self.class_probs.shape[1] - 1)

    @property
    def image_size(self) -> tuple[int, int]:
        """(H, W) of the masks."""
        return int(self.masks.shape[1]), int(self.masks.shape[2])

    @staticmethod
    def empty(height: int, width: int, num_classes: int) -> "FrameDetections":
        """No detections in an (H, W) frame with K = ``num_classes``."""
        return FrameDetections(
            masks=np.zeros((0, height, width), bool), class_probs=np.zeros((0, num_classes + 1), np.float32),
            scores=np.zeros(0, np.float32), labels=np.zeros(0, np.int64), boxes=np.zeros((0, 4), np.float32),
        )

    def select(self, keep: np.ndarray) -> "FrameDetections":
        """The subset given by a (N,) bool mask or an index array."""
        return FrameDetections(
            self.masks[keep], self.class_probs[keep], self.scores[keep], self.labels[keep],
            None if self.boxes is None else self.boxes[keep],
            None if self.features is None else self.features[keep],
        )


def boxes_from_masks(masks: np.ndarray) -> np.ndarray:
    """Tight boxes of masks.

    Args:
        masks: (N, H, W) bool.

    Returns:
        (N, 4) float32 ``x0, y0, x1, y1`` (px; x1, y1 exclusive); all zeros for an empty mask.
    """
    n = masks.shape[0]
    out = np.zeros((n, 4), np.float32)
    if n == 0:
        return out
    cols = np.asarray(masks.any(axis=1))  # (N, W)
    rows = np.asarray(masks.any(axis=2))  # (N, H)
    nonempty = cols.any(axis=1)
    w, h = cols.shape[1], rows.shape[1]
    x0 = cols.argmax(axis=1)
    x1 = w - cols[:, ::-1].argmax(axis=1)
    y0 = rows.argmax(axis=1)
    y1 = h - rows[:, ::-1].argmax(axis=1)
    out[:] = np.stack([x0, y0, x1, y1], axis=1)
    out[~nonempty] = 0
    return out
