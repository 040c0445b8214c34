"""Box mAP with faster-coco-eval (same numbers as pycocotools), overall and per class.

Inputs are a COCO ground-truth dict and predictions either as a COCO *results* list (``image_id``,
``category_id`` in the ground truth's ids, ``bbox`` xywh, ``score``) or as a COCO *dataset* dict
(e.g. pseudo-labels from ``lookaround label``), whose images are matched to the ground truth by
``file_name`` and categories by name. Whatever cannot be matched is dropped and reported.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lookaround_cli.detection.class_map import normalise_name
from lookaround_cli.errors import InputError
from lookaround_cli.io.coco import read_json


def read_coco(path_or_obj: Path | str | dict | list, what: str) -> Any:
    """A COCO JSON object from a path (or the object itself).

    Raises:
        InputError: missing or invalid file.
    """
    if isinstance(path_or_obj, (dict, list)):
        return path_or_obj
    return read_json(path_or_obj, f"{what} file")


def check_ground_truth(gt: Any, where: str = "ground truth") -> dict:
    """Validate a COCO ground-truth dict; return a deep copy with ``area``/``iscrowd``/``id`` filled in."""
    if not isinstance(gt, dict) or "images" not in gt or "categories" not in gt:
        raise InputError(f"{where}: not a COCO dataset (needs images, annotations, categories)")
    gt = copy.deepcopy(gt)
    gt.setdefault("annotations", [])
    for i, a in enumerate(gt["annotations"]):
        if "bbox" not in a:
            raise InputError(f"{where}: annotation {a.get('id', i)} has no bbox")
        a.setdefault("iscrowd", 0)
        a.setdefault("area", float(a["bbox"][2]) * float(a["bbox"][3]))
        a.setdefault("id", i + 1)
    gt.setdefault("info", {})
    return gt


@dataclass
class PreparedPredictions:
    """Predictions in the ground truth's ids, and what was dropped.

    Attributes:
        results: COCO results list.
        notes: human-readable remarks (dropped predictions, unmatched names, ...).
        dropped_unknown_image: predictions whose image is not in the ground truth.
        dropped_unknown_class: per predicted class name absent from the ground truth, the count.
    """

    results: list[dict]
    notes: list[str] = field(default_factory=list)
    dropped_unknown_image: int = 0
    dropped_unknown_class: dict[str, int] = field(default_factory=dict)


def prepare_predictions(gt: dict, pred: Any) -> PreparedPredictions:
    """Turn a results list or a COCO dataset dict into results in ``gt``'s image/category ids.

    A dataset dict's crowd annotations (``iscrowd: 1``, e.g. the ignore regions of pseudo-labels)
    are not predictions and are left out.
    """
    gt_img_ids = {int(im["id"]) for im in gt["images"]}
    gt_cat_by_name = {normalise_name(c["name"]): int(c["id"]) for c in gt["categories"]}
    out = PreparedPredictions([])
    if isinstance(pred, dict):
        if "annotations" not in pred:
            raise InputError("predictions: a dict must be a COCO dataset with images, annotations, categories")
        by_file = {str(im["file_name"]): int(im["id"]) for im in gt["images"] if "file_name" in im}
        img_map: dict[int, int | None] = {}
        for im in pred.get("images", []):
            fn = im.get("file_name")
            img_map[int(im["id"])] = by_file.get(str(fn)) if fn is not None else (int(im["id"]) if int(im["id"]) in gt_img_ids else None)
        cat_map: dict[int, int | None] = {}
        cat_names: dict[int, str] = {}
        for c in pred.get("categories", []):
            cat_names[int(c["id"])] = str(c["name"])
            cat_map[int(c["id"])] = gt_cat_by_name.get(normalise_name(str(c["name"])))
        anns = []
        for a in pred["annotations"]:
            if a.get("iscrowd", 0):  # a crowd (ignore) region is not a prediction
                continue
            im = img_map.get(int(a["image_id"])) if img_map else (int(a["image_id"]) if int(a["image_id"]) in gt_img_ids else None)
            if im is None:
                out.dropped_unknown_image += 1
                continue
            cid = cat_map.get(int(a["category_id"]))
            if cid is None:
                nm = cat_names.get(int(a["category_id"]), str(a["category_id"]))
                out.dropped_unknown_class[nm] = out.dropped_unknown_class.get(nm, 0) + 1
                continue
            anns.append({"image_id": im, "category_id": cid, "bbox": [float(v) for v in _bbox_of(a)],
                         "score": float(a.get("score", 1.0))})
        out.results = anns
    elif isinstance(pred, list):
        gt_cat_ids = {int(c["id"]) for c in gt["categories"]}
        for a in pred:
            if int(a["image_id"]) not in gt_img_ids:
                out.dropped_unknown_image += 1
                continue
            if "category_name" in a and int(a.get("category_id", -1)) not in gt_cat_ids:
                cid = gt_cat_by_name.get(normalise_name(a["category_name"]))
            else:
                cid = int(a["category_id"]) if int(a["category_id"]) in gt_cat_ids else None
            if cid is None:
                nm = str(a.get("category_name", a.get("category_id")))
                out.dropped_unknown_class[nm] = out.dropped_unknown_class.get(nm, 0) + 1
                continue
            out.results.append({"image_id": int(a["image_id"]), "category_id": cid, "bbox": [float(v) for v in _bbox_of(a)],
                                "score": float(a.get("score", 1.0))})
    else:
        raise InputError("predictions must be a COCO results list or a COCO dataset dict")
    if out.dropped_unknown_image:
        out.notes.append(f"{out.dropped_unknown_image} prediction(s) on images that are not in the ground truth were dropped")
    for nm, n in sorted(out.dropped_unknown_class.items()):
        out.notes.append(f"{n} prediction(s) of class {nm!r}, which the ground truth does not have, were dropped")
    return out


def _bbox_of(a: dict) -> list[float]:
    if "bbox" in a and a["bbox"]:
        return list(a["bbox"])
    seg = a.get("segmentation")
    if isinstance(seg, dict):
        from lookaround_cli.io.coco import rle_to_bbox

        return rle_to_bbox(seg)
    raise InputError(f"prediction {a.get('id', '?')} has neither bbox nor RLE segmentation")


@dataclass
class ClassResult:
    """Per-class numbers.

    Attributes:
        name: class name; category_id: its ground-truth id.
        ap50: AP at IoU 0.5 (None when the class has no ground truth).
        ap: AP averaged over IoU 0.5:0.95 (None likewise).
        num_gt: ground-truth boxes (non-crowd); num_pred: predictions.
        precision50: (101,) interpolated precision at the 101 COCO recall thresholds, IoU 0.5
            (None without ground truth).
    """

    name: str
    category_id: int
    ap50: float | None
    ap: float | None
    num_gt: int
    num_pred: int
    precision50: list[float] | None = None


@dataclass
class EvalResult:
    """Box detection metrics.

    Attributes:
        map50: mean over classes with ground truth of AP@0.5 (COCO's stats[1]).
        map: mean AP@[.5:.95] (stats[0]).
        per_class: one :class:`ClassResult` per ground-truth category evaluated.
        stats: the 12 COCO summary numbers.
        num_images / num_gt / num_pred: counts.
        images_without_gt: ground-truth images with no (non-crowd) annotation.
        preds_on_images_without_gt: predictions on those (they all count as false positives).
        recall_thresholds: (101,) the recall axis of ``precision50``.
        notes: remarks about the inputs.
    """

    map50: float
    map: float
    per_class: list[ClassResult]
    stats: list[float]
    num_images: int
    num_gt: int
    num_pred: int
    images_without_gt: int
    preds_on_images_without_gt: int
    recall_thresholds: list[float]
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["per_class"] = [dict(c.__dict__) for c in self.per_class]
        return d


def _silent(*_a: Any, **_k: Any) -> None:
    return None


def evaluate_boxes(gt: Any, pred: Any, classes: list[str] | None = None) -> EvalResult:
    """Box mAP@0.5 and mAP@[.5:.95], overall and per class.

    Args:
        gt: COCO ground truth (path or dict).
        pred: predictions (path, results list or COCO dataset dict).
        classes: restrict to these ground-truth category names (default: all of them).

    Raises:
        InputError: unreadable inputs, or ``classes`` naming categories the ground truth lacks.
    """
    from faster_coco_eval import COCO, COCOeval_faster

    gt = check_ground_truth(read_coco(gt, "ground truth"))
    prep = prepare_predictions(gt, read_coco(pred, "predictions"))
    notes = list(prep.notes)
    cats = sorted(gt["categories"], key=lambda c: int(c["id"]))
    if classes:
        by_name = {normalise_name(c["name"]): c for c in cats}
        missing = [c for c in classes if normalise_name(c) not in by_name]
        if missing:
            raise InputError(f"classes {missing} are not in the ground truth (it has {[c['name'] for c in cats]})")
        cats = [by_name[normalise_name(c)] for c in classes]
    cat_ids = [int(c["id"]) for c in cats]
    results = [r for r in prep.results if r["category_id"] in set(cat_ids)]
    if not results:
        notes.append("no predictions: every AP is 0")
    gt_per_img: dict[int, int] = {}
    gt_per_cat: dict[int, int] = {c: 0 for c in cat_ids}
    for a in gt["annotations"]:
        if not a.get("iscrowd", 0) and int(a["category_id"]) in gt_per_cat:
            gt_per_img[int(a["image_id"])] = gt_per_img.get(int(a["image_id"]), 0) + 1
            gt_per_cat[int(a["category_id"])] += 1
    no_gt_imgs = {int(im["id"]) for im in gt["images"]} - set(gt_per_img)
    on_empty = sum(1 for r in results if r["image_id"] in no_gt_imgs)
    if no_gt_imgs:
        notes.append(f"{len(no_gt_imgs)} image(s) have no ground truth; the {on_empty} prediction(s) on them count as false positives")
    pred_per_cat = {c: 0 for c in cat_ids}
    for r in results:
        pred_per_cat[r["category_id"]] += 1
    for c in cats:
        if gt_per_cat[int(c["id"])] == 0:
            notes.append(f"class {c['name']!r} has no ground truth: not scored ({pred_per_cat[int(c['id'])]} prediction(s) ignored)")
        elif pred_per_cat[int(c["id"])] == 0 and results:
            notes.append(f"class {c['name']!r} has no predictions: AP 0")

    coco_gt = COCO(gt, print_function=_silent)
    coco_dt = coco_gt.loadRes(copy.deepcopy(results))
    ev = COCOeval_faster(coco_gt, coco_dt, "bbox", print_function=_silent)
    ev.params.catIds = cat_ids
    ev.evaluate()
    ev.accumulate()
    ev.summarize()
    stats = [float(s) for s in ev.stats[:12]]
    prec = np.asarray(ev.eval["precision"])  # (T, R, K, A, M)
    order = list(np.unique(cat_ids))  # evaluate() sorts the category ids
    per_class = []
    for c in sorted(cats, key=lambda c: int(c["id"])):
        k = order.index(int(c["id"]))
        p50 = prec[0, :, k, 0, -1]
        pall = prec[:, :, k, 0, -1]
        has = bool(np.all(p50 > -1)) and gt_per_cat[int(c["id"])] > 0
        per_class.append(ClassResult(
            name=str(c["name"]), category_id=int(c["id"]),
            ap50=float(np.mean(p50)) if has else None,
            ap=float(np.mean(pall[pall > -1])) if has else None,
            num_gt=gt_per_cat[int(c["id"])], num_pred=pred_per_cat[int(c["id"])],
            precision50=[float(x) for x in p50] if has else None,
        ))
    map50 = max(stats[1], 0.0)
    mapall = max(stats[0], 0.0)
    return EvalResult(map50=map50, map=mapall, per_class=per_class, stats=stats, num_images=len(gt["images"]),
                      num_gt=sum(gt_per_cat.values()), num_pred=len(results), images_without_gt=len(no_gt_imgs),
                      preds_on_images_without_gt=on_empty,
                      recall_thresholds=[float(x) for x in ev.params.recThrs], notes=notes)


def check_images_overlap(gt: Any, pred: Any, gt_where: str, pred_where: str) -> None:
    """Refuse predictions none of whose images is in the ground truth (mAP 0.00 that means nothing).

    Args:
        gt: the ground-truth COCO dict.
        pred: a COCO results list or a COCO dataset dict (pseudo-labels).
        gt_where / pred_where: the files, for the message.

    Raises:
        InputError: naming both files and an example image id (and file name) from each.
    """
    gt = check_ground_truth(gt, gt_where)
    prep = prepare_predictions(gt, pred)
    if prep.results or not prep.dropped_unknown_image:
        return
    g = gt["images"][0] if gt["images"] else {}
    if isinstance(pred, dict):
        p = (pred.get("images") or [{}])[0]
    else:
        p = {"id": pred[0].get("image_id")} if pred else {}

    def example(im: dict) -> str:
        return f"id {im.get('id')}" + (f" ({im['file_name']})" if im.get("file_name") else "")

    raise InputError(f"{pred_where}: none of its {prep.dropped_unknown_image} predictions is on an image of the ground truth "
                     f"{gt_where} (e.g. prediction image {example(p)}, ground-truth image {example(g)}); "
                     "were they made on another dataset, or with other image ids?")
