"""Score a detector on datasets with ground truth: run (or reuse) its cached detections, turn them into
COCO results, and pool several test datasets into one evaluation.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from lookaround_cli.detection.cache import DetectionCache, run_detection
from lookaround_cli.errors import InputError
from lookaround_cli.evaluation.coco_eval import read_coco
from lookaround_cli.evaluation.predictions import detections_to_results, frame_image_ids
from lookaround_cli.io.dataset import Dataset


def detector_results(ds: Dataset, detector: Any, name: str, gt: dict, overwrite: bool = False,
                     progress: Callable[[int, int], None] | None = None, gt_where: str | None = None) -> tuple[list[dict[str, Any]], DetectionCache]:
    """COCO results of ``detector`` on every frame of ``ds`` that ``gt`` lists.

    Args:
        ds: the dataset.
        detector: a :class:`~lookaround_cli.detection.inference.Detector`.
        name: detection cache name (``DATASET/detections/NAME``; reused when the weights match).
        gt: the ground-truth COCO dict (``file_name`` = the frame's colour path).
        overwrite: recompute a cache made with other weights or settings.
        progress: ``progress(done, total)`` of the detection run.
        gt_where: the ground truth's file, for error messages (default: the dataset's own).

    Returns:
        The results list (COCO ``[{image_id, category_id, bbox, score}]``) and the cache.

    Raises:
        InputError: no ground-truth image is a frame of ``ds``.
    """
    cache = run_detection(ds, name, detector, overwrite=overwrite, progress=progress)
    ids = frame_image_ids([r.rgb for r in ds.records], gt)
    if not any(i is not None for i in ids):
        raise InputError(f"{gt_where or ds.annotation_path()}: none of its images is a frame of {ds.root} "
                         "(file_name must be the frame's rgb path)")
    results = detections_to_results(((ids[fi], b, s, lab) for fi, b, s, lab in cache.iter_boxes()), cache.class_names, gt)
    return results, cache


def pool_coco(parts: list[tuple[dict, list[dict[str, Any]]]]) -> tuple[dict, list[dict[str, Any]]]:
    """Merge several (ground truth, results) pairs into one, so that mAP is computed over all images.

    Image and annotation ids are renumbered; categories are matched by name (the first part's ids
    are kept, categories only later parts have are appended).

    Args:
        parts: ``[(gt_coco_dict, results_list), ...]``.

    Returns:
        ``(gt, results)`` over the union of the images.
    """
    cats: list[dict] = []
    cat_by_name: dict[str, int] = {}
    images: list[dict] = []
    anns: list[dict] = []
    results: list[dict[str, Any]] = []
    for k, (gt, res) in enumerate(parts):
        cat_map: dict[int, int] = {}
        for c in gt["categories"]:
            if c["name"] not in cat_by_name:
                cid = int(c["id"]) if int(c["id"]) not in {x["id"] for x in cats} else max(x["id"] for x in cats) + 1
                cat_by_name[c["name"]] = cid
                cats.append({**c, "id": cid})
            cat_map[int(c["id"])] = cat_by_name[c["name"]]
        img_map: dict[int, int] = {}
        for im in gt["images"]:
            img_map[int(im["id"])] = len(images) + 1
            images.append({**im, "id": len(images) + 1, "file_name": f"{k}/{im.get('file_name', im['id'])}"})
        for a in gt.get("annotations", []):
            anns.append({**a, "id": len(anns) + 1, "image_id": img_map[int(a["image_id"])],
                         "category_id": cat_map.get(int(a["category_id"]), int(a["category_id"]))})
        for r in res:
            if int(r["image_id"]) not in img_map:
                continue
            cid = int(r["category_id"])
            results.append({**r, "image_id": img_map[int(r["image_id"])], "category_id": cat_map.get(cid, cid) if cid != -1 else -1})
    return {"images": images, "annotations": anns, "categories": cats}, results


def load_ground_truth(ds: Dataset) -> dict:
    """The dataset's ``annotations/ground_truth.json`` as a COCO dict (clear error when it has none)."""
    path = ds.annotation_path()
    if not path.is_file():
        raise InputError(f"{ds.root}: no ground truth ({path} is missing); record it with `lookaround sim testset`")
    return read_coco(path, "ground truth")
