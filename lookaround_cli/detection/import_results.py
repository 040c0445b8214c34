"""Import instance predictions in the COCO results format into a detection cache.

``lookaround detect DATASET --import PRED.json --detector NAME`` turns the outputs of any detector
(Ultralytics YOLO-seg, Detectron2, MMDetection, Grounded-SAM style auto-labellers) into the same
cache ``lookaround detect`` writes from a torchvision checkpoint, so ``label`` works unchanged.

The file is a JSON list of detections (the COCO results format), or a JSON object with
``annotations`` (the detections) and, optionally, ``images`` and ``categories``. Each detection:

- **image**: ``file_name`` (the frame's colour path relative to the dataset, e.g.
  ``rgb/000012.jpg``, or any path ending in it, or its file name or stem), or ``image_id``: a
  string is matched like a file name; a number through an images table (the file's ``images``,
  or ``ids_from``), else to a frame whose file stem is that number (``rgb/000012.jpg`` = 12, the
  way Ultralytics numbers images).
- **class**: ``category_name`` (or ``category`` / ``label``), or ``category_id`` through a
  categories table (the file's ``categories``, ``ids_from``, or ``class_names`` for ids 1..S);
  without any table, ids 1..K are the task classes in order.
- ``score`` in [0, 1]; ``segmentation`` as RLE (compressed or uncompressed, its ``size`` must be
  the frame's H, W) or polygons (pixel coordinates, rasterised like pycocotools); optional
  ``bbox`` (x, y, w, h; default: the mask's tight box) and ``class_probs``.
- ``class_probs``: the detector's class distribution, background first, then the detector's
  classes in table order (the task classes when there is no table); summed onto the task classes
  by name (:class:`~lookaround_cli.detection.class_map.ClassMap`) and renormalised.

Where only a score is given, the distribution is formed as: the score on the predicted class and
``1 - score`` on background (``rest = "background"``, the default, as for a one-vs-rest
detector), or ``1 - score`` shared evenly by background and the other classes
(``rest = "uniform"``). An imported cache has no box-head features (``feature_dim`` 0): ``label``
does not use them, and ``finetune`` computes its triplet features from the model it trains.

Classes the detector declares (in its categories table) that are no task class are dropped and
counted; a class that is neither a task class nor declared is an error, unless
``drop_other_classes``.
"""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.detection.cache import (
    DetectionCache,
    dataset_fingerprint,
    write_cache,
)
from lookaround_cli.detection.class_map import ClassMap, normalise_name, synonyms
from lookaround_cli.errors import InputError
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.core.detections import (
    PROB_SUM_TOL,
    FrameDetections,
    boxes_from_masks,
)

NAME_KEYS = ("category_name", "category", "label")
REST_RULES = ("background", "uniform")


@dataclass(frozen=True)
class ImportConfig:
    """How to read a predictions file.

    Attributes:
        classes: the task classes (None: the detector's own from its categories table, the paper's
            six for a COCO label space of 80+ classes, or the names the detections use).
        class_names: the detector's classes for ``category_id`` 1..S when the file has no
            categories table.
        ids_from: a COCO file whose ``images`` / ``categories`` the ids refer to (e.g. the
            dataset JSON registered in Detectron2 or MMDetection).
        rest: where ``1 - score`` goes when a detection has no ``class_probs``: ``background``
            (our choice, default) or ``uniform``.
        min_score: detections scoring below this are left out.
        drop_other_classes: skip detections of classes that are no task class instead of refusing them.
        box_masks: a detection without ``segmentation`` gets its filled box as mask (else an error).
        skip_unknown_images: leave out detections on images that are no frame of the dataset (e.g.
            the detector ran on the whole recording, the dataset holds part of it) instead of refusing them.
        chunk_size: frames per cache chunk.
    """

    classes: tuple[str, ...] | None = None
    class_names: tuple[str, ...] | None = None
    ids_from: str | None = None
    rest: str = "background"
    min_score: float = 0.0
    drop_other_classes: bool = False
    box_masks: bool = False
    skip_unknown_images: bool = False
    chunk_size: int = 64

    def validate(self) -> None:
        """Raises InputError naming the bad field."""
        if self.rest not in REST_RULES:
            raise InputError(f"import rest must be one of {', '.join(REST_RULES)}, got {self.rest!r}")
        if not 0 <= self.min_score <= 1:
            raise InputError(f"import min_score must be in [0, 1], got {self.min_score}")
        if self.chunk_size < 1:
            raise InputError(f"import chunk_size must be >= 1, got {self.chunk_size}")


@dataclass
class ImportReport:
    """What an import read and kept.

    Attributes:
        read: detections in the file.
        imported: detections in the cache.
        below_min_score: left out by ``min_score``.
        unknown_images: left out because their image is no frame (``skip_unknown_images``).
        dropped_classes: detections left out per class name (classes that are no task class).
        frames_with_detections: frames with at least one imported detection.
        frames_not_in_file: dataset frames the file does not mention (they get no detections).
        notes: remarks to show the user.
    """

    read: int = 0
    imported: int = 0
    below_min_score: int = 0
    unknown_images: int = 0
    dropped_classes: dict[str, int] = field(default_factory=dict)
    frames_with_detections: int = 0
    frames_not_in_file: int = 0
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class _Det:
    label: int
    score: float
    probs: np.ndarray
    bbox: np.ndarray | None
    rle: dict


class _FrameIndex:
    """Dataset frames by colour path, file name and stem."""

    def __init__(self, ds: Dataset) -> None:
        self.ds = ds
        self.by_path = {r.rgb: r.index for r in ds.records}
        self.by_name: dict[str, int | None] = {}
        self.by_stem: dict[str, int | None] = {}
        for r in ds.records:
            name = Path(r.rgb).name
            stem = Path(r.rgb).stem
            self.by_name[name] = None if name in self.by_name else r.index
            self.by_stem[stem] = None if stem in self.by_stem else r.index

    def find(self, ref: str) -> int | None:
        ref = ref.replace("\\", "/")
        ref = ref.removeprefix("./")
        if ref in self.by_path:
            return self.by_path[ref]
        for rel, idx in self.by_path.items():
            if ref.endswith("/" + rel):
                return idx
        name = Path(ref).name
        if name in self.by_name:
            return self.by_name[name]
        stem = Path(ref).stem
        return self.by_stem.get(stem)

    def find_number(self, number: int) -> int | None:
        hits = [i for s, i in self.by_stem.items() if s.isdigit() and int(s) == number]
        return hits[0] if len(hits) == 1 and hits[0] is not None else None


def _id_map(doc: Any, where: str, section: str, key: str) -> dict[int, str] | None:
    """``{id: str(entry[key])}`` over a COCO document's ``section``; None when it has none."""
    if not isinstance(doc, dict) or section not in doc:
        return None
    try:
        return {int(e["id"]): str(e[key]) for e in doc[section]}
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{where}: {section} need 'id' and '{key}'") from None


def _categories(doc: Any, where: str) -> dict[int, str] | None:
    return _id_map(doc, where, "categories", "name")


def _images(doc: Any, where: str) -> dict[int, str] | None:
    return _id_map(doc, where, "images", "file_name")


def _task_lookup(classes: tuple[str, ...]) -> dict[str, int]:
    """Normalised name (and synonyms) -> task label 1..K; exact names win over synonyms."""
    out = {normalise_name(c): k for k, c in enumerate(classes, start=1)}
    for k, c in enumerate(classes, start=1):
        for s in synonyms(c):
            out.setdefault(s, k)
    return out


def _mask_rle(seg: Any, h: int, w: int, where: str) -> dict | None:
    """The segmentation as a compressed RLE of an (h, w) frame (None: no segmentation)."""
    if seg is None or (isinstance(seg, list) and not seg):
        return None
    if isinstance(seg, dict):
        try:
            sh, sw = (int(v) for v in seg["size"])
            counts = seg["counts"]
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{where}: segmentation RLE needs 'size' [H, W] and 'counts'") from None
        if (sh, sw) != (h, w):
            raise InputError(f"{where}: mask size {sh}x{sw} (H x W) but the frame is {h}x{w}; "
                             "the masks must be at the frame's resolution (resize them, or ingest at that size)")
        if isinstance(counts, list):
            if sum(int(c) for c in counts) != h * w:
                raise InputError(f"{where}: uncompressed RLE counts sum to {sum(int(c) for c in counts)}, expected {h}*{w}")
            return coco_io.mask_to_rle(coco_io.rle_to_mask({"size": [h, w], "counts": counts}))
        if isinstance(counts, bytes):
            counts = counts.decode("ascii")
        if not isinstance(counts, str):
            raise InputError(f"{where}: RLE counts must be a string or a list of run lengths")
        return {"size": [h, w], "counts": counts}
    if isinstance(seg, list):
        polys = seg if isinstance(seg[0], list) else [seg]
        try:
            polys = [[float(v) for v in p] for p in polys]
        except (TypeError, ValueError):
            raise InputError(f"{where}: polygons must be lists of numbers [x0, y0, x1, y1, ...]") from None
        polys = [p for p in polys if len(p) >= 6 and len(p) % 2 == 0]
        if not polys:
            raise InputError(f"{where}: no polygon with at least 3 points")
        from faster_coco_eval.core import mask as fce_mask

        rle = fce_mask.merge(fce_mask.frPyObjects(polys, h, w))
        counts = rle["counts"]
        return {"size": [h, w], "counts": counts.decode("ascii") if isinstance(counts, bytes) else str(counts)}
    raise InputError(f"{where}: segmentation must be an RLE dict or a list of polygons, got {type(seg).__name__}")


def read_predictions(dataset: Dataset, path: Path | str, config: ImportConfig = ImportConfig()
                     ) -> tuple[list[list[_Det]], tuple[str, ...], ClassMap | None, ImportReport, str]:
    """Parse and check a predictions file against a dataset.

    Returns:
        Per dataset frame its detections, the task classes, the class map (None without a
        categories table), the report and the content key (hash of the inputs and settings).

    Raises:
        InputError: naming the file and the detection at fault.
    """
    config.validate()
    path = Path(path)
    doc = coco_io.read_json(path, "predictions file")
    if isinstance(doc, dict) and "annotations" in doc:
        items = doc["annotations"]
    elif isinstance(doc, list):
        items = doc
    else:
        raise InputError(f"{path}: expected the COCO results format: a JSON list of detections, "
                         "or an object with 'annotations' (and optional 'images', 'categories')")
    ref_doc = coco_io.read_json(Path(config.ids_from), "ids_from COCO file") if config.ids_from else None
    where_ref = str(config.ids_from)
    cats = _categories(doc, str(path))
    if cats is None and ref_doc is not None:
        cats = _categories(ref_doc, where_ref)
    if cats is None and config.class_names:
        cats = {k: n for k, n in enumerate(config.class_names, start=1)}
    images = _images(doc, str(path))
    if images is None and ref_doc is not None:
        images = _images(ref_doc, where_ref)
    report = ImportReport(read=len(items))
    source_names = tuple(cats[k] for k in sorted(cats)) if cats else None
    # the task classes
    order_guessed = False
    if config.classes:
        classes = tuple(config.classes)
    elif source_names:
        classes = DEFAULT_TASK_CLASSES if len(source_names) >= 80 else source_names
    else:
        seen: list[str] = []
        for it in items:
            n = next((it.get(k) for k in NAME_KEYS if isinstance(it, dict) and isinstance(it.get(k), str)), None)
            if n is not None and n not in seen:
                seen.append(n)
        if not seen:
            raise InputError(f"{path}: the detections give only category_id and there is no categories table: "
                             "pass the task classes (ids 1..K in that order), the detector's class names, or a COCO file with its categories")
        classes = tuple(seen)
        order_guessed = True
        report.notes.append(f"task classes from the names the detections use, in order of appearance: {', '.join(classes)}")
    K = len(classes)
    lookup = _task_lookup(classes)
    cmap = ClassMap.from_names(source_names, classes) if source_names else None
    src_pos = {cid: j + 1 for j, cid in enumerate(sorted(cats))} if cats else {}  # category id -> class_probs column
    frames = _FrameIndex(dataset)
    per: list[list[_Det]] = [[] for _ in range(len(dataset))]
    mentioned = np.zeros(len(dataset), bool)
    dropped: Counter[str] = Counter()
    numeric_ids = False
    for k, it in enumerate(items):
        where = f"{path}: detection {k}"
        if not isinstance(it, dict):
            raise InputError(f"{where}: not a JSON object")
        # image
        ref = it.get("file_name")
        img = it.get("image_id")
        idx: int | None
        if isinstance(ref, str):
            idx = frames.find(ref)
        elif isinstance(img, str):
            ref = img
            idx = frames.find(img)
        elif isinstance(img, (int, float)) and not isinstance(img, bool) and float(img).is_integer():
            if images is not None:
                if int(img) not in images:
                    raise InputError(f"{where}: image_id {int(img)} is not in the images table "
                                     f"({'the file' if _images(doc, str(path)) is not None else where_ref})")
                ref = images[int(img)]
                idx = frames.find(ref)
            else:
                ref = str(int(img))
                idx = frames.find_number(int(img))
                numeric_ids = True
        else:
            raise InputError(f"{where}: no image: give 'file_name' (the frame's colour path) or 'image_id'")
        if idx is None and config.skip_unknown_images:
            report.unknown_images += 1
            continue
        if idx is None:
            example = dataset.records[0].rgb if len(dataset) else "rgb/000000.jpg"
            raise InputError(f"{where}: image {ref!r} is not a frame of {dataset.root} (name images by the frame's colour "
                             f"path, e.g. {example}, its file name or stem; numeric ids need an images table)")
        mentioned[idx] = True
        # class
        name = next((it[key] for key in NAME_KEYS if isinstance(it.get(key), str)), None)
        cid = it.get("category_id")
        label: int | None = None
        declared = False
        src_col: int | None = None
        if name is None and cid is not None:
            try:
                cid = int(cid)
            except (TypeError, ValueError):
                raise InputError(f"{where}: category_id {cid!r} is not an integer") from None
            if cats is not None:
                if cid not in cats:
                    raise InputError(f"{where}: category_id {cid} is not among the detector's categories "
                                     f"({', '.join(f'{i}={n}' for i, n in sorted(cats.items())[:10])}{', ...' if len(cats) > 10 else ''})")
                name, declared, src_col = cats[cid], True, src_pos[cid]
            elif 1 <= cid <= K:
                label = cid
            else:
                raise InputError(f"{where}: category_id {cid} is outside the task classes 1..{K} ({', '.join(classes)}); "
                                 "give the detector's categories (a COCO file or its class names) or add the class to the task classes")
        elif name is None:
            raise InputError(f"{where}: no class: give 'category_id' or 'category_name'")
        if label is None:
            assert name is not None
            label = lookup.get(normalise_name(name))
            if cats is not None and src_col is None:
                match = [i for i, n in cats.items() if normalise_name(n) == normalise_name(name)]
                if match:
                    declared, src_col = True, src_pos[match[0]]
            if label is None:
                if declared or config.drop_other_classes:
                    dropped[name] += 1
                    continue
                raise InputError(f"{where}: class {name!r} is not a task class ({', '.join(classes)}); "
                                 "add it to the task classes or skip such detections (drop other classes)")
        # score and class distribution
        probs_in = it.get("class_probs")
        score_in = it.get("score")
        if score_in is not None:
            try:
                score = float(score_in)
            except (TypeError, ValueError):
                raise InputError(f"{where}: score {score_in!r} is not a number") from None
            if not 0.0 <= score <= 1.0:
                raise InputError(f"{where}: score {score} is outside [0, 1]")
        if probs_in is not None:
            if order_guessed:
                raise InputError(f"{where}: class_probs need the order of the classes: give the task classes "
                                 "(ids 1..K in class_probs order) or a categories table")
            try:
                p = np.asarray(probs_in, np.float64).reshape(-1)
            except (TypeError, ValueError):
                raise InputError(f"{where}: class_probs must be a list of numbers") from None
            want = (len(cats) + 1) if cats is not None else K + 1
            if p.size != want:
                raise InputError(f"{where}: class_probs has {p.size} entries, expected {want} "
                                 f"(background first, then the {'detector' if cats is not None else 'task'} classes in order)")
            if not np.all(np.isfinite(p)) or p.min() < 0 or abs(p.sum() - 1.0) > PROB_SUM_TOL:
                raise InputError(f"{where}: class_probs must be non-negative and sum to 1 (they sum to {p.sum():.4g})")
            row = cmap.map_probs(p[None])[0] if cmap is not None else p.astype(np.float32)
            if score_in is None:
                score = float(row[label])
        elif score_in is None:
            raise InputError(f"{where}: no score and no class_probs")
        else:
            row = np.zeros(K + 1, np.float32)
            if config.rest == "background":
                row[0] = 1.0 - score
            else:
                row[:] = (1.0 - score) / K
            row[label] = score
        if score < config.min_score:
            report.below_min_score += 1
            continue
        # mask and box
        h, w = dataset.cameras[dataset.records[idx].camera].height, dataset.cameras[dataset.records[idx].camera].width
        bbox = it.get("bbox")
        box = None
        if bbox is not None:
            try:
                x, y, bw, bh = (float(v) for v in bbox)
            except (TypeError, ValueError):
                raise InputError(f"{where}: bbox must be [x, y, w, h]") from None
            box = np.array([x, y, x + bw, y + bh], np.float32)
        rle = _mask_rle(it.get("segmentation"), h, w, where)
        if rle is None:
            if not config.box_masks or box is None:
                raise InputError(f"{where}: no segmentation; the map needs instance masks (export masks from a "
                                 "segmentation model, or use the filled boxes as masks)")
            m = np.zeros((h, w), bool)
            x0, y0 = max(0, int(np.floor(box[0]))), max(0, int(np.floor(box[1])))
            m[y0:int(np.ceil(box[3])), x0:int(np.ceil(box[2]))] = True
            rle = coco_io.mask_to_rle(m)
        per[idx].append(_Det(int(label), float(score), np.asarray(row, np.float32), box, rle))
    report.imported = sum(len(p) for p in per)
    report.dropped_classes = dict(sorted(dropped.items()))
    report.frames_with_detections = int(sum(1 for p in per if p))
    report.frames_not_in_file = int((~mentioned).sum())
    if numeric_ids:
        report.notes.append("numeric image ids were matched to frames by file stem (rgb/000012.jpg = 12); "
                            "give a COCO file with the images the ids refer to if they come from a COCO image list")
    if report.unknown_images:
        report.notes.append(f"left out: {report.unknown_images} detection(s) on images that are no frame of the dataset")
    if dropped:
        report.notes.append("left out, no task class: " + ", ".join(f"{n} ({c})" for n, c in report.dropped_classes.items()))
    if report.frames_not_in_file:
        report.notes.append(f"{report.frames_not_in_file} of {len(dataset)} frames are not in the file: they get no detections")
    digest = hashlib.sha256(path.read_bytes())
    if config.ids_from:
        digest.update(Path(config.ids_from).read_bytes())
    settings = {**asdict(config), "ids_from": None, "classes": list(classes), "dataset": dataset_fingerprint(dataset)}
    digest.update(json.dumps(settings, sort_keys=True, default=list).encode())
    return per, classes, cmap, report, digest.hexdigest()[:16]


def _frame_detections(dets: list[_Det], h: int, w: int, k: int) -> FrameDetections:
    if not dets:
        return FrameDetections.empty(h, w, k)
    masks = coco_io.rles_to_masks([d.rle for d in dets], h, w)
    boxes = np.stack([d.bbox if d.bbox is not None else boxes_from_masks(masks[j:j + 1])[0] for j, d in enumerate(dets)])
    return FrameDetections(masks=masks, class_probs=np.stack([d.probs for d in dets]),
                           scores=np.array([d.score for d in dets], np.float32),
                           labels=np.array([d.label for d in dets], np.int64), boxes=boxes)


def import_predictions(dataset: Dataset | Path | str, path: Path | str, name: str, config: ImportConfig = ImportConfig(),
                       overwrite: bool = False, progress: Callable[[int, int], None] | None = None
                       ) -> tuple[DetectionCache, ImportReport]:
    """Read a predictions file into ``DATASET/detections/NAME`` (the cache ``label`` reads).

    Args:
        dataset: the dataset.
        path: the predictions (COCO results JSON, see the module docstring).
        name: cache name.
        config: how to read it.
        overwrite: replace a cache of that name made from other inputs.
        progress: ``update(done_frames, total_frames)``.

    Returns:
        The cache and what was imported. Importing the same file with the same settings again
        returns the existing cache (``frames_run`` 0).

    Raises:
        InputError: a bad file (one line naming the file and the detection); OutputExistsError.
    """
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    path = Path(path)
    per, classes, cmap, report, key = read_predictions(ds, path, config)
    meta = {"key": key, "detector": {"source": "import", "path": str(path), "sha256": hashlib.sha256(path.read_bytes()).hexdigest()},
            "model_config": None, "class_map": cmap.to_dict() if cmap is not None else None,
            "class_names": list(classes), "settings": {**asdict(config), "classes": list(classes)},
            "import": report.to_dict(), "feature_dim": 0}

    def frames(i: int) -> FrameDetections:
        cam = ds.cameras[ds.records[i].camera]
        return _frame_detections(per[i], cam.height, cam.width, len(classes))

    cache = write_cache(ds, name, meta, frames, config.chunk_size, overwrite, progress)
    return cache, report
