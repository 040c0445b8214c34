"""Side-by-side pictures: the detector's raw output next to the pseudo-labels of the same frame."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from lookaround_cli.core.detections import FrameDetections, boxes_from_masks
from lookaround_cli.io.atomic import write_bytes_atomic
from lookaround_cli.viz.colors import class_colors

_FONT = cv2.FONT_HERSHEY_SIMPLEX


def draw_overlay(rgb: np.ndarray, masks: np.ndarray, boxes_xywh: np.ndarray, colors: np.ndarray, texts: list[str],
                 alpha: float = 0.45) -> np.ndarray:
    """Masks (translucent, with outlines), boxes and captions drawn over an image.

    Args:
        rgb: (H, W, 3) uint8 image.
        masks: (N, H, W) bool.
        boxes_xywh: (N, 4) boxes (px).
        colors: (N, 3) uint8 RGB.
        texts: N captions.
        alpha: mask opacity.

    Returns:
        (H, W, 3) uint8 RGB picture.
    """
    out = rgb.astype(np.float32).copy()
    H, W = rgb.shape[:2]
    scale = max(H / 480.0, 0.4)
    for m, c in zip(masks, colors):
        out[m] = out[m] * (1 - alpha) + np.asarray(c, np.float32) * alpha
    img = np.clip(out, 0, 255).astype(np.uint8)
    for m, b, c, t in zip(masks, boxes_xywh, colors, texts):
        col = tuple(int(x) for x in c)
        contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(img, contours, -1, col, max(1, int(round(scale))))
        x, y, w, h = (int(round(v)) for v in b)
        cv2.rectangle(img, (x, y), (x + max(w - 1, 0), y + max(h - 1, 0)), col, max(1, int(round(2 * scale))))
        fs = 0.45 * scale
        (tw, th), base = cv2.getTextSize(t, _FONT, fs, 1)
        ty = y - 3 if y - th - 4 >= 0 else min(y + th + 3, H - 2)
        cv2.rectangle(img, (x, ty - th - 2), (x + tw + 2, ty + base - 1), col, -1)
        lum = 0.299 * col[0] + 0.587 * col[1] + 0.114 * col[2]
        cv2.putText(img, t, (x + 1, ty - 1), _FONT, fs, (0, 0, 0) if lum > 140 else (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _titled(img: np.ndarray, title: str) -> np.ndarray:
    H, W = img.shape[:2]
    bar_h = max(18, int(24 * H / 480))
    bar = np.full((bar_h, W, 3), 32, np.uint8)
    cv2.putText(bar, title, (6, bar_h - 6), _FONT, 0.5 * bar_h / 24, (255, 255, 255), 1, cv2.LINE_AA)
    return np.concatenate([bar, img], axis=0)


def side_by_side(rgb: np.ndarray, raw: FrameDetections, label_masks: np.ndarray, label_boxes_xywh: np.ndarray,
                 label_classes: np.ndarray, label_texts: list[str], class_names: tuple[str, ...] | list[str],
                 title_left: str = "detector", title_right: str = "pseudo-labels") -> np.ndarray:
    """Raw detections (left) and pseudo-labels (right) of one frame, coloured by class.

    Args:
        rgb: (H, W, 3) uint8 image.
        raw: the frame's detections.
        label_masks: (M, H, W) bool pseudo-label masks.
        label_boxes_xywh: (M, 4) their boxes.
        label_classes: (M,) their classes 1..K.
        label_texts: M captions.
        class_names: task classes (label order 1..K).
        title_left, title_right: panel titles.

    Returns:
        (H + bar, 2W, 3) uint8 RGB picture.
    """
    n = len(raw)
    boxes = raw.boxes if raw.boxes is not None else boxes_from_masks(raw.masks)
    bx = np.stack([boxes[:, 0], boxes[:, 1], boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]], axis=1) if n else np.zeros((0, 4))
    texts = [f"{class_names[int(c) - 1]} {s:.2f}" for c, s in zip(raw.labels, raw.scores)]
    left = draw_overlay(rgb, raw.masks, bx, class_colors(raw.labels), texts)
    right = draw_overlay(rgb, label_masks, label_boxes_xywh, class_colors(label_classes), label_texts)
    return np.concatenate([_titled(left, f"{title_left}: {n}"), _titled(right, f"{title_right}: {len(label_masks)}")], axis=1)


def save_png(path: Path | str, rgb: np.ndarray) -> Path:
    """Write an RGB uint8 image as PNG, atomically."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    write_bytes_atomic(path, buf.tobytes())
    return Path(path)
