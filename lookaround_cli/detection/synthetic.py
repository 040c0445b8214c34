"""Tiny synthetic detection datasets (coloured shapes with masks) for tests, benchmarks and demos.

Each class has its own colour and shape; a fixed set of object instances reappears in several
frames at other positions and sizes ("views"), so ground truth carries ``instance_id`` and
pseudo-labels with ``class_probs`` can be derived from it.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.dataset import DatasetWriter

_COLOURS = [(200, 60, 60), (60, 170, 60), (60, 80, 200), (210, 190, 50), (160, 60, 190), (50, 180, 190)]


def _draw(shape_id: int, h: int, w: int, cx: float, cy: float, r: float) -> np.ndarray:
    m = np.zeros((h, w), np.uint8)
    c = (int(round(cx)), int(round(cy)))
    s = shape_id % 6
    if s == 0:
        cv2.rectangle(m, (int(cx - 1.4 * r), int(cy - 0.7 * r)), (int(cx + 1.4 * r), int(cy + 0.7 * r)), 1, -1)
    elif s == 1:
        cv2.circle(m, c, int(r), 1, -1)
    elif s == 2:
        cv2.rectangle(m, (int(cx - r), int(cy - r)), (int(cx + r), int(cy + r)), 1, -1)
    elif s == 3:
        pts = np.array([[cx, cy - r], [cx + r, cy + r], [cx - r, cy + r]], np.int32)
        cv2.fillPoly(m, [pts], 1)
    elif s == 4:
        cv2.ellipse(m, c, (int(1.3 * r), int(0.6 * r)), 0, 0, 360, 1, -1)
    else:
        cv2.rectangle(m, (int(cx - 0.5 * r), int(cy - 1.3 * r)), (int(cx + 0.5 * r), int(cy + 1.3 * r)), 1, -1)
    return m.astype(bool)


def make_synthetic_dataset(root: Path | str, frames: int = 8, width: int = 128, height: int = 96,
                           instances: int = 6, per_frame: int = 2, seed: int = 0,
                           classes: tuple[str, ...] = DEFAULT_TASK_CLASSES, overwrite: bool = True,
                           pseudo_labels: bool = True) -> Path:
    """Write a dataset with ground truth (``annotations/ground_truth.json``) and, optionally,
    pseudo-labels (``labels/synthetic.json``: the same boxes/masks with ``class_probs`` that put
    0.8 on the true class, 0.1 on another and 0.1 on background, and ``score``).

    Args:
        root: dataset folder.
        frames: number of frames.
        width, height: image size (px).
        instances: number of distinct object instances (instance ``i`` has class ``i % K``).
        per_frame: objects drawn per frame: frame f shows instances f, f+1, ... (mod instances), so
            consecutive frames share instances (several views of each).
        seed: random seed.
        classes: class names.
        overwrite: replace an existing dataset.
        pseudo_labels: also write the pseudo-label file.

    Returns:
        The dataset folder.
    """
    rng = np.random.default_rng(seed)
    k = len(classes)
    intr = Intrinsics(fx=width * 0.9, fy=width * 0.9, cx=(width - 1) / 2, cy=(height - 1) / 2, width=width, height=height)
    images, gt_anns, pl_anns = [], [], []
    root = Path(root)
    with DatasetWriter(root, overwrite=overwrite, rgb_format="png", source={"kind": "synthetic shapes", "seed": seed}) as w:
        w.add_camera("cam", intr)
        aid = 1
        for f in range(frames):
            base = rng.integers(70, 140, size=3)
            rgb = np.clip(base[None, None, :] + rng.normal(0, 12, size=(height, width, 3)), 0, 255).astype(np.uint8)
            depth = np.full((height, width), 3.0, np.float32)
            chosen = [(f + j) % instances for j in range(per_frame)]  # consecutive frames share instances
            slots = np.linspace(0.25, 0.75, per_frame) if per_frame > 1 else np.array([0.5])
            for j, inst in enumerate(chosen):
                cls = inst % k
                r = float(rng.uniform(0.12, 0.2) * min(width, height))
                cx = float(slots[j] * width + rng.uniform(-0.05, 0.05) * width)
                cy = float(rng.uniform(0.35, 0.65) * height)
                m = _draw(cls, height, width, cx, cy, r)
                col = np.array(_COLOURS[cls % len(_COLOURS)]) + rng.integers(-15, 15, size=3)
                rgb[m] = np.clip(col, 0, 255).astype(np.uint8)
                depth[m] = 2.0
                if m.sum() < 4:
                    continue
                gt_anns.append(coco_io.make_annotation(aid, f + 1, cls + 1, mask=m, instance_id=int(inst)))
                probs = np.zeros(k + 1)
                probs[cls + 1] = 0.8
                probs[(cls + 1) % k + 1] += 0.1
                probs[0] = 0.1
                pl_anns.append(coco_io.make_annotation(aid, f + 1, cls + 1, mask=m, instance_id=int(inst),
                                                       class_probs=[float(p) for p in probs], score=0.8))
                aid += 1
            T = np.eye(4)
            T[0, 3] = 0.1 * f
            rec = w.add_frame(rgb=rgb, depth_m=depth, T_world_cam=T, stamp_ns=f * 100_000_000, camera="cam", episode="ep0")
            images.append(coco_io.make_image(f + 1, width, height, rec.rgb))
        w.write_annotations("ground_truth", coco_io.make_coco(images, gt_anns, classes))
    if pseudo_labels:
        coco_io.save_coco(root / "labels" / "synthetic.json", coco_io.make_coco(images, pl_anns, classes))
    return root
