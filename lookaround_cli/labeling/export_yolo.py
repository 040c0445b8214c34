"""Pseudo-labels as an Ultralytics YOLO-seg dataset (no Ultralytics needed to write or read it).

Layout::

    OUT/data.yaml                 path (this folder), train, val, names {0: class, ...}, nc
    OUT/images/{train,val}/NAME   the frames' colour images (hard links, else copies)
    OUT/labels/{train,val}/STEM.txt
        one line per object: ``class x1 y1 x2 y2 ...`` — class index from 0 (task label - 1), then
        the polygon's vertices as x / width, y / height in [0, 1] (6 decimals)

Polygons are the outer contours of the label masks (OpenCV ``findContours``). A mask in several
pieces (an object split by an occluder) becomes one polygon: the pieces are joined by zero-width
bridges to their nearest points, as Ultralytics' own COCO converter does, so one line stays one
object. Holes are filled (the format has no holes). Ignore regions (crowd boxes) have no YOLO
equivalent and are left out; frames without labels get an empty file (background images).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.atomic import write_bytes_atomic
from lookaround_cli.labeling.export_split import SPLITS, ExportReport, split_frames, staged_export


def mask_polygon(mask: np.ndarray, min_points: int = 3) -> np.ndarray | None:
    """One polygon (P, 2) float64 of pixel coordinates covering a mask's pieces; None for an empty mask.

    Args:
        mask: (H, W) bool.
        min_points: pieces whose contour has fewer vertices are left out.
    """
    contours, _ = cv2.findContours(np.ascontiguousarray(mask, np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    parts = [c.reshape(-1, 2).astype(np.float64) for c in contours if len(c) >= min_points]
    if not parts:
        return None
    parts.sort(key=lambda p: -cv2.contourArea(p.astype(np.float32)))
    main = parts[0]
    inserts: dict[int, list[np.ndarray]] = {}
    for p in parts[1:]:
        d = ((main[:, None, :] - p[None, :, :]) ** 2).sum(axis=2)
        a, b = np.unravel_index(int(d.argmin()), d.shape)
        # leave main at vertex a, go round p from its nearest vertex b back to b, return to a
        loop = np.concatenate([np.roll(p, -int(b), axis=0), p[int(b):int(b) + 1], main[int(a):int(a) + 1]])
        inserts.setdefault(int(a), []).append(loop)
    out = []
    for i, v in enumerate(main):
        out.append(v[None])
        out.extend(inserts.get(i, []))
    return np.concatenate(out)


def polygon_line(label: int, poly: np.ndarray, width: int, height: int) -> str:
    """``class x1 y1 ...`` with coordinates normalised by the image size (class = task label - 1)."""
    xy = poly / np.array([width, height], np.float64)
    xy = np.clip(xy, 0.0, 1.0)
    return f"{label - 1} " + " ".join(f"{v:.6f}" for v in xy.ravel())


def _yaml(out: Path, names: list[str], has_val: bool) -> str:
    lines = ["# Ultralytics YOLO-seg dataset written by lookaround (pseudo-labels)",
             f"path: {json_str(str(out.resolve()))}", "train: images/train",
             f"val: {'images/val' if has_val else 'images/train'}", f"nc: {len(names)}", "names:"]
    lines += [f"  {k}: {json_str(n)}" for k, n in enumerate(names)]
    return "\n".join(lines) + "\n"


def json_str(text: str) -> str:
    """A YAML-safe scalar (JSON strings are valid YAML)."""
    import json

    return json.dumps(text)


def export_yolo(dataset_root: Path | str, labels: dict, out: Path | str, val_fraction: float = 0.1,
                overwrite: bool = False) -> ExportReport:
    """Write a label file as an Ultralytics YOLO-seg dataset.

    An :class:`~lookaround_cli.labeling.export_split.Exporter`: its arguments and errors.
    """
    root, out = Path(dataset_root), Path(out)
    names = [str(c["name"]) for c in sorted(labels["categories"], key=lambda c: int(c["id"]))]
    rank = {int(c["id"]): k + 1 for k, c in enumerate(sorted(labels["categories"], key=lambda c: int(c["id"])))}
    rep = ExportReport(out)
    with staged_export(out, overwrite, root, "yolo") as tmp:
        frames = split_frames(labels, val_fraction)
        for part in SPLITS:
            rep.images[part] = len(frames[part])
            rep.objects[part] = 0
            for fr in frames[part]:
                w, h = int(fr.image["width"]), int(fr.image["height"])
                fr.place(root, tmp / "images" / part)
                lines = []
                for a in fr.annotations:
                    if a.get("iscrowd"):
                        rep.ignored += 1
                        continue
                    seg = a.get("segmentation")
                    if seg is None:
                        rep.empty_masks += 1
                        continue
                    poly = mask_polygon(coco_io.segmentation_to_mask(seg, h, w))
                    if poly is None:
                        rep.empty_masks += 1
                        continue
                    if int(a["category_id"]) not in rank:
                        raise InputError(f"annotation {a.get('id')}: category_id {a['category_id']} is not in the categories")
                    lines.append(polygon_line(rank[int(a["category_id"])], poly, w, h))
                rep.objects[part] += len(lines)
                write_bytes_atomic(tmp / "labels" / part / (Path(fr.name).stem + ".txt"),
                                   ("\n".join(lines) + ("\n" if lines else "")).encode())
        (tmp / "images" / "val").mkdir(parents=True, exist_ok=True)
        (tmp / "labels" / "val").mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(tmp / "data.yaml", _yaml(out, names, rep.images["val"] > 0).encode())
    rep.files = [out / "data.yaml"]
    return rep
