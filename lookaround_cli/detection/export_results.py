"""A detection cache as COCO results: the file format ``detect --import`` reads, and that COCO tools
(pycocotools ``loadRes``, faster-coco-eval) evaluate.

Each detection: ``image_id`` (frame index + 1, the image ids of ``lookaround label``'s output),
``file_name`` (the frame's colour path), ``category_id`` (task label 1..K), ``category_name``,
``bbox`` (x, y, w, h px), ``score``, ``segmentation`` (compressed RLE) and ``class_probs``
(K+1 floats, background first). Floats are written from their float32 values, so an import of the
file restores the cache's numbers exactly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lookaround_cli.detection.cache import DetectionCache
from lookaround_cli.errors import OutputExistsError
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.atomic import write_json_atomic
from lookaround_cli.io.dataset import Dataset


def cache_results(dataset: Dataset, name: str, min_score: float = 0.0, frames: list[int] | None = None) -> list[dict[str, Any]]:
    """The detections ``name`` of a dataset as a COCO results list.

    Args:
        dataset: the dataset.
        name: the detection cache.
        min_score: leave out detections scoring below this.
        frames: only these frame indices (default: all).
    """
    cache = DetectionCache.open(dataset, name)
    names = cache.class_names
    keep = None if frames is None else {int(i) for i in frames}
    out: list[dict[str, Any]] = []
    for i, det in enumerate(cache):
        if keep is not None and i not in keep:
            continue
        rec = dataset.records[i]
        rles = coco_io.masks_to_rles(det.masks)
        for j in range(len(det)):
            s = float(det.scores[j])
            if s < min_score:
                continue
            lab = int(det.labels[j])
            assert det.boxes is not None  # a cache always stores boxes
            x0, y0, x1, y1 = (float(v) for v in det.boxes[j])
            out.append({"image_id": i + 1, "file_name": rec.rgb, "category_id": lab, "category_name": names[lab - 1],
                        "bbox": [x0, y0, x1 - x0, y1 - y0], "score": s, "segmentation": rles[j],
                        "class_probs": [float(p) for p in det.class_probs[j]]})
    return out


def export_results(dataset: Dataset, name: str, out: Path | str, min_score: float = 0.0,
                   frames: list[int] | None = None, overwrite: bool = False) -> int:
    """Write :func:`cache_results` to ``out`` (atomically, compact JSON); returns the number of detections.

    Raises:
        OutputExistsError: ``out`` exists and ``overwrite`` is false.
    """
    out = Path(out)
    if out.exists() and not overwrite:
        raise OutputExistsError(f"{out}: exists; choose another file or pass `overwrite=True`")
    res = cache_results(dataset, name, min_score, frames)
    write_json_atomic(out, res, indent=None)
    return len(res)
