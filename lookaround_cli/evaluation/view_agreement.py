"""Does a detector agree with itself across the views of one object? The premise measurement, with ground truth.

For a dataset with ground-truth instance masks that identify objects across frames
(``annotations[].instance_id``, or ``track_id``) and a detection source (a ``detect`` cache, or
``gt`` / ``gt-noisy[:SEED]``), every ground-truth annotation is one *view* of its object.

- **Matching** (per frame, any class): detections scoring at least ``score_threshold`` are matched
  one-to-one to the frame's ground truth by IoU (mask IoU by default, box IoU with
  ``match="box"``), greedily from the highest IoU down; a pair needs IoU >= ``iou``. A view with a
  matched detection is *detected*; its predicted class is the detection's label and its
  probability row the detection's ``class_probs``.
- **Per object** (objects with at least ``min_views`` views): detection rate = detected views /
  views; *modal class* = the most frequent predicted class over its detected views (ties: the
  larger summed probability, then the lower class id); **view agreement** = share of its detected
  views whose class is the modal class; *modal correct* = the modal class is its true class
  (an object never detected has no modal class and counts as not correct); *entropy* = entropy
  (nats) of the mean probability row of its detected views, background included (as the voxel
  map's disagreement, :func:`lookaround_cli.mapping.disagreement.entropy`).
- **Per viewing condition**: the views of those objects binned by distance, angle to the object's
  front, truncation and occlusion (see :mod:`lookaround_cli.sim.view_factors`; distance falls back to
  the median depth under the ground-truth mask when the annotation does not record it; the other
  factors are left out when not recorded). Per bin: detection rate, agreement (detected views whose
  class is their object's modal class, the object's modal class taken over all its views) and
  accuracy (detected views whose class is the true class).

The per-object statistics are shared with the label-free score on map instances
(:mod:`lookaround_cli.labeling.map_consistency`) through :func:`object_statistics`.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lookaround_cli import __version__
from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.viz.agreement import bin_label

FORMAT = "lookaround-view-agreement"
VERSION = 1
#: The viewing conditions, in report order.
FACTORS = ("distance_m", "front_angle_deg", "box_inside", "mask_visible")
FACTOR_TITLES = {"distance_m": "viewing distance (m)", "front_angle_deg": "angle to the object's front (deg)",
                 "box_inside": "truncation: share of the box inside the image",
                 "mask_visible": "occlusion: visible share of the mask"}
Progress = Callable[[int, int], None]


def _default_bins() -> dict[str, tuple[float, ...]]:
    # bins are [lo, hi); the top edges of the two shares sit above 1 so that 1.0 (untruncated,
    # unoccluded) is a bin of its own
    return {"distance_m": (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, float("inf")),
            "front_angle_deg": (0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0001),
            "box_inside": (0.0, 0.5, 0.8, 0.99, 1.0001),
            "mask_visible": (0.0, 0.25, 0.5, 0.75, 0.99, 1.0001)}


@dataclass
class AgreementConfig:
    """Settings of the premise measurement.

    Attributes:
        iou: IoU a detection needs to match a ground-truth view (0.5).
        match: ``"mask"`` (mask IoU) or ``"box"`` (box IoU).
        score_threshold: detections scoring lower are ignored (0.5: the label methods' map threshold).
        min_views: objects with fewer views are left out (3).
        bins: factor -> bin edges (``[lo, hi)`` bins).
    """

    iou: float = 0.5
    match: str = "mask"
    score_threshold: float = 0.5
    min_views: int = 3
    bins: dict[str, tuple[float, ...]] = field(default_factory=_default_bins)

    def validate(self) -> "AgreementConfig":
        """Raise InputError naming the first bad key."""
        if self.match not in ("mask", "box"):
            raise InputError(f"view agreement match must be 'mask' or 'box', got {self.match!r}")
        if not 0 < self.iou <= 1:
            raise InputError(f"view agreement iou must be in (0, 1], got {self.iou}")
        if not 0 <= self.score_threshold <= 1:
            raise InputError(f"view agreement score_threshold must be in [0, 1], got {self.score_threshold}")
        if self.min_views < 1:
            raise InputError(f"view agreement min_views must be >= 1, got {self.min_views}")
        for k, e in self.bins.items():
            if k not in FACTORS:
                raise InputError(f"view agreement bins: unknown factor {k!r} (known: {', '.join(FACTORS)})")
            if len(e) < 2 or any(b <= a for a, b in zip(e, e[1:])):
                raise InputError(f"view agreement bins {k}: edges must be at least two and increasing, got {list(e)}")
        return self


# ----------------------------------------------------------------------------- matching
def mask_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) IoU of (N, H, W) and (M, H, W) bool masks."""
    a2 = np.asarray(a, bool).reshape(len(a), -1)
    b2 = np.asarray(b, bool).reshape(len(b), -1)
    if not len(a2) or not len(b2):
        return np.zeros((len(a2), len(b2)))
    inter = a2.astype(np.float32) @ b2.T.astype(np.float32)
    union = a2.sum(1)[:, None] + b2.sum(1)[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1), 0.0)


def match_by_iou(iou: np.ndarray, thr: float) -> np.ndarray:
    """One-to-one greedy matching, highest IoU first.

    Args:
        iou: (N, M) IoU of N ground-truth views and M detections.
        thr: IoU a pair needs.

    Returns:
        (N,) int64 index of each view's detection, -1 where unmatched.
    """
    n, m = iou.shape
    out = np.full(n, -1, np.int64)
    if not n or not m:
        return out
    order = np.argsort(-iou, axis=None, kind="stable")
    used_g, used_d = np.zeros(n, bool), np.zeros(m, bool)
    for flat in order:
        g, d = divmod(int(flat), m)
        if iou[g, d] < thr:
            break
        if used_g[g] or used_d[d]:
            continue
        out[g], used_g[g], used_d[d] = d, True, True
    return out


def _xyxy_to_xywh(b: np.ndarray) -> np.ndarray:
    b = np.asarray(b, np.float64).reshape(-1, 4)
    return np.stack([b[:, 0], b[:, 1], b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]], axis=1)


def match_frame(gt_masks: np.ndarray, gt_boxes: np.ndarray, dets: FrameDetections, cfg: AgreementConfig) -> tuple[np.ndarray, np.ndarray]:
    """Match one frame's ground-truth views to its detections (any class).

    Args:
        gt_masks: (N, H, W) bool ground-truth masks.
        gt_boxes: (N, 4) COCO xywh boxes (px).
        dets: the frame's detections (those under ``cfg.score_threshold`` are ignored).
        cfg: settings.

    Returns:
        ``det_index`` (N,) int64 into ``dets`` (-1 = unmatched) and ``iou`` (N,) float64 of the match (0 when none).
    """
    from lookaround_cli.core.detections import boxes_from_masks
    from lookaround_cli.evaluation.label_quality import box_iou_xywh

    keep = np.flatnonzero(dets.scores >= cfg.score_threshold)
    n = len(gt_boxes)
    if not n or not keep.size:
        return np.full(n, -1, np.int64), np.zeros(n)
    if cfg.match == "mask":
        iou = mask_iou(gt_masks, dets.masks[keep])
    else:
        db = dets.boxes if dets.boxes is not None else boxes_from_masks(dets.masks)
        iou = box_iou_xywh(gt_boxes, _xyxy_to_xywh(db[keep]))
    m = match_by_iou(iou, cfg.iou)
    got = m >= 0
    out = np.full(n, -1, np.int64)
    out[got] = keep[m[got]]
    vals = np.zeros(n)
    vals[got] = iou[np.flatnonzero(got), m[got]]
    return out, vals


#: the per-view columns :func:`collect_frame` fills (one array per frame each)
VIEW_COLUMNS = ("frame", "object_id", "ref_class", "pred_class", "iou", "probs")


def collect_frame(cols: dict[str, list], frame: int, object_ids: np.ndarray, ref_class: np.ndarray,
                  masks: np.ndarray, boxes: np.ndarray, dets: FrameDetections, cfg: AgreementConfig,
                  num_classes: int) -> None:
    """Match one frame's reference views to its detections and append them to ``cols``.

    Args:
        cols: :data:`VIEW_COLUMNS` -> list of per-frame arrays, appended to in place.
        frame: the frame index.
        object_ids: (N,) the objects (or map instances) the views belong to.
        ref_class: (N,) their reference class ids (ground truth, or the map's consensus).
        masks: (N, H, W) bool reference masks; boxes: (N, 4) COCO xywh (px).
        dets: the frame's detections.
        cfg: matching settings.
        num_classes: K (probability rows have K + 1 entries).
    """
    n = len(object_ids)
    idx, iou = match_frame(masks, boxes, dets, cfg)
    got = idx >= 0
    pred = np.zeros(n, np.int64)
    pred[got] = dets.labels[idx[got]]
    probs = np.zeros((n, num_classes + 1), np.float32)
    if got.any():
        probs[got] = dets.class_probs[idx[got]]
    cols["frame"].append(np.full(n, frame, np.int64))
    cols["object_id"].append(np.asarray(object_ids, np.int64))
    cols["ref_class"].append(np.asarray(ref_class, np.int64))
    cols["pred_class"].append(pred)
    cols["iou"].append(iou)
    cols["probs"].append(probs)


# ----------------------------------------------------------------------------- views and objects
@dataclass
class Views:
    """One row per view (an object in a frame).

    Attributes:
        frame: (V,) int64 dataset frame index.
        object_id: (V,) int64 object id (ground-truth ``instance_id``, or map instance id).
        ref_class: (V,) int64 the object's reference class (true class; a map instance's consensus class).
        pred_class: (V,) int64 the matched detection's class, 0 where the view is not detected.
        iou: (V,) float64 IoU of the match (0 when none).
        probs: (V, K+1) float32 the matched detection's probability row (zeros when none).
        factors: factor name -> (V,) float64 value (NaN where unknown).
    """

    frame: np.ndarray
    object_id: np.ndarray
    ref_class: np.ndarray
    pred_class: np.ndarray
    iou: np.ndarray
    probs: np.ndarray
    factors: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    @property
    def detected(self) -> np.ndarray:
        """(V,) bool: the view has a matched detection."""
        return self.pred_class > 0


@dataclass
class ObjectStats:
    """Per-object statistics (one row per object, sorted by object id).

    Attributes:
        object_id: (U,) int64.
        ref_class: (U,) int64 reference class (the true class, or a map instance's consensus class).
        views: (U,) int64 number of views.
        detected: (U,) int64 views with a matched detection.
        modal_class: (U,) int64 most frequent predicted class (0 when never detected).
        agreement: (U,) float64 detected views of the modal class / detected views (NaN when never detected).
        ref_agreement: (U,) float64 detected views of the reference class / detected views (NaN when never detected).
        entropy: (U,) float64 entropy (nats) of the mean probability row of the detected views (NaN when never detected).
        class_counts: (U, K+1) int64 detected views per predicted class (column 0 unused).
    """

    object_id: np.ndarray
    ref_class: np.ndarray
    views: np.ndarray
    detected: np.ndarray
    modal_class: np.ndarray
    agreement: np.ndarray
    ref_agreement: np.ndarray
    entropy: np.ndarray
    class_counts: np.ndarray

    def __len__(self) -> int:
        return int(self.object_id.shape[0])

    @property
    def detection_rate(self) -> np.ndarray:
        """(U,) detected / views."""
        return self.detected / np.maximum(self.views, 1)

    @property
    def modal_correct(self) -> np.ndarray:
        """(U,) bool: the modal class is the reference class (False when never detected)."""
        return (self.modal_class > 0) & (self.modal_class == self.ref_class)

    def select(self, keep: np.ndarray) -> "ObjectStats":
        """The rows in ``keep`` ((U,) bool or indices)."""
        return ObjectStats(*(getattr(self, f.name)[keep] for f in dataclasses.fields(self)))


def object_statistics(views: Views, num_classes: int) -> tuple[ObjectStats, np.ndarray]:
    """Per-object statistics of a view table (vectorised).

    Args:
        views: the views (every view of an object shares its ``ref_class``; the first one is used).
        num_classes: K (class ids 1..K; ``probs`` has K+1 columns).

    Returns:
        The statistics and ``row`` (V,) int64, each view's row in them.
    """
    from lookaround_cli.mapping.disagreement import entropy

    ids, first, row = np.unique(views.object_id, return_index=True, return_inverse=True)
    u, k1 = len(ids), num_classes + 1
    det = views.detected
    counts = np.zeros((u, k1), np.float64)
    np.add.at(counts, (row[det], views.pred_class[det]), 1.0)
    psum = np.zeros((u, k1), np.float64)
    if views.probs.size:
        np.add.at(psum, row[det], views.probs[det].astype(np.float64))
    n_det = counts.sum(1)
    n_views = np.bincount(row, minlength=u).astype(np.int64)
    # integer counts first; the summed probability (scaled below 1) breaks ties, then the lower id
    score = counts[:, 1:] + 0.5 * psum[:, 1:] / (n_det[:, None] + 1.0)
    modal = np.where(n_det > 0, np.argmax(score, axis=1) + 1, 0).astype(np.int64)
    ref = views.ref_class[first].astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        agree = np.where(n_det > 0, counts[np.arange(u), modal] / n_det, np.nan)
        ref_ok = (ref >= 0) & (ref < k1)
        ref_agree = np.where((n_det > 0) & ref_ok, counts[np.arange(u), np.clip(ref, 0, k1 - 1)] / np.maximum(n_det, 1), np.nan)
        ent = np.where(n_det > 0, entropy(psum / np.maximum(n_det, 1)[:, None]), np.nan)
    stats = ObjectStats(ids.astype(np.int64), ref, n_views, n_det.astype(np.int64), modal, agree, ref_agree, ent,
                        counts.astype(np.int64))
    return stats, row.astype(np.int64)


def factor_breakdown(views: Views, modal_of_view: np.ndarray, factor: str, edges: tuple[float, ...]) -> list[dict[str, Any]]:
    """Detection rate, agreement and accuracy of the views in each bin of one factor.

    Args:
        views: the views.
        modal_of_view: (V,) the modal class of each view's object.
        factor: a key of ``views.factors``.
        edges: bin edges (``[lo, hi)`` bins).

    Returns:
        One dict per bin: ``lo``, ``hi``, ``views``, ``objects``, ``detected``, ``detection_rate``,
        ``agreement``, ``accuracy`` (rates None where a bin has no (detected) view).
    """
    vals = views.factors.get(factor)
    if vals is None:
        vals = np.full(len(views), np.nan)
    det = views.detected
    out = []
    for lo, hi in zip(edges, edges[1:]):
        inb = np.isfinite(vals) & (vals >= lo) & (vals < hi)
        n, nd = int(inb.sum()), int((inb & det).sum())
        sel = inb & det
        out.append({
            "lo": float(lo), "hi": float(hi), "views": n, "objects": int(np.unique(views.object_id[inb]).size),
            "detected": nd, "detection_rate": (nd / n) if n else None,
            "agreement": float(np.mean(views.pred_class[sel] == modal_of_view[sel])) if nd else None,
            "accuracy": float(np.mean(views.pred_class[sel] == views.ref_class[sel])) if nd else None,
        })
    return out


def _median(x: np.ndarray) -> float | None:
    x = np.asarray(x, np.float64)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else None


def _mean(x: np.ndarray) -> float | None:
    x = np.asarray(x, np.float64)
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if x.size else None


def summarise_objects(stats: ObjectStats, views: Views, row: np.ndarray) -> dict[str, Any]:
    """Headline numbers of a set of objects (those in ``stats``; ``row`` maps views to them, -1 = left out)."""
    inc = row >= 0
    det = views.detected & inc
    detected_objects = stats.detected > 0
    return {
        "objects": len(stats), "objects_detected": int(detected_objects.sum()), "views": int(inc.sum()),
        "views_detected": int(det.sum()),
        "view_detection_rate": float(det.sum() / inc.sum()) if inc.any() else None,
        "agreement_median": _median(stats.agreement), "agreement_mean": _mean(stats.agreement),
        "modal_correct_share": float(stats.modal_correct.mean()) if len(stats) else None,
        "modal_correct_share_detected": float(stats.modal_correct[detected_objects].mean()) if detected_objects.any() else None,
        "detection_rate_median": _median(stats.detection_rate), "detection_rate_mean": _mean(stats.detection_rate),
        "view_accuracy": float(np.mean(views.pred_class[det] == views.ref_class[det])) if det.any() else None,
        "entropy_median": _median(stats.entropy),
    }


# ----------------------------------------------------------------------------- the measurement
@dataclass
class AgreementResult:
    """The outcome of :func:`measure_view_agreement`.

    Attributes:
        classes: task classes (label order 1..K).
        config: the settings used.
        views: every view of every annotated object (also those under ``min_views``).
        objects: statistics of the objects with at least ``min_views`` views.
        summary: headline numbers (see :func:`summarise_objects`).
        per_class: class name -> the same numbers over its objects.
        factors: factor -> per-bin rows (:func:`factor_breakdown`) over the objects' views.
        factors_known: factor -> share of those views where the factor is known.
        inputs: what was measured (dataset, detections, ground truth).
        notes: remarks (missing factors, frames without ground truth...).
    """

    classes: tuple[str, ...]
    config: AgreementConfig
    views: Views
    objects: ObjectStats
    summary: dict[str, Any]
    per_class: dict[str, dict[str, Any]]
    factors: dict[str, list[dict[str, Any]]]
    factors_known: dict[str, float]
    inputs: dict[str, Any]
    notes: list[str] = field(default_factory=list)

    def object_rows(self) -> list[dict[str, Any]]:
        """One JSON row per measured object."""
        o = self.objects
        name = lambda c: self.classes[c - 1] if 0 < c <= len(self.classes) else None  # noqa: E731
        return [{"object_id": int(o.object_id[i]), "class": name(int(o.ref_class[i])), "views": int(o.views[i]),
                 "detected": int(o.detected[i]), "detection_rate": round(float(o.detection_rate[i]), 4),
                 "modal_class": name(int(o.modal_class[i])), "modal_correct": bool(o.modal_correct[i]),
                 "agreement": None if not np.isfinite(o.agreement[i]) else round(float(o.agreement[i]), 4),
                 "entropy": None if not np.isfinite(o.entropy[i]) else round(float(o.entropy[i]), 4),
                 "predicted": {name(c): int(o.class_counts[i, c]) for c in np.flatnonzero(o.class_counts[i]) if c > 0}}
                for i in range(len(o))]

    def to_dict(self) -> dict[str, Any]:
        """The JSON document (``agreement.json``)."""
        cfg = dataclasses.asdict(self.config)
        cfg["bins"] = {k: [None if not np.isfinite(x) else x for x in v] for k, v in cfg["bins"].items()}
        return {"format": FORMAT, "version": VERSION, "created_by": f"lookaround {__version__}",
                "created_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                "inputs": self.inputs, "config": cfg, "classes": list(self.classes), "summary": self.summary,
                "per_class": self.per_class,
                "factors": {k: [{**r, "hi": None if not np.isfinite(r["hi"]) else r["hi"]} for r in rows]
                            for k, rows in self.factors.items()},
                "factors_known": self.factors_known, "objects": self.object_rows(), "notes": list(self.notes)}


def _depth_median(depth: np.ndarray, mask: np.ndarray) -> float:
    d = depth[mask]
    d = d[np.isfinite(d) & (d > 0)]
    return float(np.median(d)) if d.size else float("nan")


def collect_views(dataset: Any, source: Any, gt: Any, config: AgreementConfig | None = None,
                  progress: Progress | None = None) -> Views:
    """Match every ground-truth view of a dataset to its frame's detections.

    Args:
        dataset: the :class:`~lookaround_cli.io.dataset.Dataset`.
        source: a detection source (:mod:`lookaround_cli.detection.sources`).
        gt: its :class:`~lookaround_cli.detection.sources.GroundTruth` (same classes as the source).
        config: settings.
        progress: ``progress(done_frames, total_frames)``.

    Returns:
        The views, with the factors the annotations record (distance from depth where not recorded).
    """
    cfg = (config or AgreementConfig()).validate()
    K = len(gt.classes)
    cols: dict[str, list] = {k: [] for k in VIEW_COLUMNS}
    fac: dict[str, list[float]] = {f: [] for f in FACTORS}
    n = len(dataset)
    for i in range(n):
        g = gt.frames[i]
        if g is not None and len(g):
            intr = dataset.intrinsics(i)
            views = g.views if len(g.views) == len(g) else [{}] * len(g)
            need_depth = any("distance_m" not in v for v in views)
            depth = dataset.load_depth(i) if need_depth else None
            dets = source.get(i, depth)
            masks = g.masks(intr.height, intr.width)
            collect_frame(cols, i, g.instance_ids, g.labels, masks, g.boxes, dets, cfg, K)
            for j, v in enumerate(views):
                for f in FACTORS:
                    x = v.get(f)
                    if x is None and f == "distance_m" and depth is not None:
                        x = _depth_median(depth, masks[j])
                    fac[f].append(float(x) if x is not None else float("nan"))
        if progress:
            progress(i + 1, n)

    def cat(key: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
        return np.concatenate(cols[key]).astype(dtype) if cols[key] else np.zeros(shape, dtype)

    return Views(cat("frame", (0,), np.int64), cat("object_id", (0,), np.int64), cat("ref_class", (0,), np.int64),
                 cat("pred_class", (0,), np.int64), cat("iou", (0,), np.float64), cat("probs", (0, K + 1), np.float32),
                 {f: np.asarray(v, np.float64) for f, v in fac.items()})


def analyse_views(views: Views, classes: tuple[str, ...], config: AgreementConfig | None = None,
                  inputs: dict[str, Any] | None = None, notes: list[str] | None = None) -> AgreementResult:
    """Per-object, per-class and per-factor statistics of a view table (no I/O; what the tests drive).

    Args:
        views: the views (``ref_class`` = the true class).
        classes: task classes (label order 1..K).
        config: settings (``min_views``, ``bins``).
        inputs: recorded in the result.
        notes: remarks, extended here.

    Returns:
        The result.
    """
    cfg = (config or AgreementConfig()).validate()
    K = len(classes)
    stats_all, row_all = object_statistics(views, K)
    keep = stats_all.views >= cfg.min_views
    stats = stats_all.select(keep)
    new_row = np.where(keep, np.cumsum(keep) - 1, -1)
    row = new_row[row_all] if len(row_all) else row_all
    notes = list(notes or [])
    left = int((~keep).sum())
    if left:
        notes.append(f"{left} object(s) seen in fewer than {cfg.min_views} views are left out")
    summary = summarise_objects(stats, views, row)
    per_class = {}
    for c, name in enumerate(classes, start=1):
        sel = stats.ref_class == c
        if sel.any():
            sub_row = np.where(sel, np.cumsum(sel) - 1, -1)  # object row -> row among the class's objects
            per_class[name] = summarise_objects(stats.select(sel), views, np.where(row >= 0, sub_row[np.maximum(row, 0)], -1))
    inc = row >= 0
    sub = Views(views.frame[inc], views.object_id[inc], views.ref_class[inc], views.pred_class[inc], views.iou[inc],
                views.probs[inc], {k: v[inc] for k, v in views.factors.items()})
    modal_of_view = stats.modal_class[row[inc]]
    factors, known = {}, {}
    for f in FACTORS:
        vals = sub.factors.get(f, np.full(len(sub), np.nan))
        known[f] = float(np.isfinite(vals).mean()) if len(sub) else 0.0
        if known[f] == 0.0:
            notes.append(f"{FACTOR_TITLES[f]}: not recorded in the ground truth (annotations[].view.{f}); no breakdown")
            continue
        factors[f] = factor_breakdown(sub, modal_of_view, f, cfg.bins.get(f, _default_bins()[f]))
    if not len(stats):
        notes.append(f"no object is seen in {cfg.min_views} or more views: nothing to measure")
    return AgreementResult(tuple(classes), cfg, views, stats, summary, per_class, factors, known, dict(inputs or {}), notes)


def measure_view_agreement(dataset: Any, detections: Any, config: AgreementConfig | None = None,
                           classes: tuple[str, ...] | None = None, gt_path: Path | str | None = None,
                           progress: Progress | None = None) -> AgreementResult:
    """The premise measurement on a dataset with ground truth.

    Args:
        dataset: a :class:`~lookaround_cli.io.dataset.Dataset` or its folder.
        detections: a detection cache name under ``DATASET/detections/``, ``gt``, ``gt-noisy[:SEED]``,
            or a :class:`~lookaround_cli.detection.sources.DetectionSource`.
        config: settings.
        classes: task classes (default: the detections').
        gt_path: ground-truth COCO file (default: ``DATASET/annotations/ground_truth.json``).
        progress: ``progress(done_frames, total_frames)``.

    Returns:
        The result (write it with :func:`write_agreement_report`).

    Raises:
        InputError: no ground truth, ground truth without object ids, unknown detections.
    """
    from lookaround_cli.detection.sources import GT_NAMES, GroundTruth, open_source, parse_source_name
    from lookaround_cli.io.dataset import Dataset

    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    cfg = (config or AgreementConfig()).validate()
    gt_file = Path(gt_path) if gt_path is not None else ds.annotation_path("ground_truth")
    if not gt_file.is_file():
        raise InputError(f"{gt_file}: no ground truth; the premise measurement needs ground-truth masks with "
                         "instance_id per annotation (simulator logs have them; for a real recording label a few objects by hand)")
    if isinstance(detections, str):
        is_gt = parse_source_name(detections)[0] in GT_NAMES
        from lookaround_cli.classes import DEFAULT_TASK_CLASSES

        if is_gt:
            task = tuple(classes) if classes else DEFAULT_TASK_CLASSES
            gt = GroundTruth.load(ds, task, gt_file)
            source = open_source(ds, detections, task, gt=gt)
        else:
            source = open_source(ds, detections, tuple(classes) if classes else None)
    else:
        source = detections
    task = tuple(source.class_names)
    gt = GroundTruth.load(ds, task, gt_file)
    if gt is None:  # pragma: no cover - checked above
        raise InputError(f"{gt_file}: no ground truth")
    if not gt.has_instance_ids:
        raise InputError(f"{gt_file}: annotations have no instance_id (or track_id): objects cannot be followed across "
                         "frames; add the object's id to every annotation")
    views = collect_views(ds, source, gt, cfg, progress)
    inputs = {"dataset": str(ds.root), "detections": source.describe(), "ground_truth": str(gt_file), "frames": len(ds)}
    return analyse_views(views, task, cfg, inputs, list(gt.notes))


# ----------------------------------------------------------------------------- report
def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}"


def _num(x: float | None, nd: int = 2) -> str:
    return "n/a" if x is None else f"{x:.{nd}f}"


def markdown_report(doc: dict[str, Any], title: str = "View agreement (the premise measurement)") -> str:
    """Markdown of an ``agreement.json`` document."""
    s, cfg = doc["summary"], doc["config"]
    det = doc["inputs"].get("detections", {})
    lines = [f"# {title}", "",
             f"- dataset: `{doc['inputs'].get('dataset')}` ({doc['inputs'].get('frames')} frames)",
             f"- detections: `{det.get('name') if isinstance(det, dict) else det}`",
             f"- ground truth: `{doc['inputs'].get('ground_truth')}`",
             f"- matching: {cfg['match']} IoU >= {cfg['iou']}, any class, one-to-one, detections scoring >= "
             f"{cfg['score_threshold']}; objects seen in >= {cfg['min_views']} views", "",
             "## Summary", "",
             "| objects | detected | views | view detection rate | view agreement (median / mean) | modal class right "
             "(all / detected) | view accuracy | entropy (median, nats) |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|",
             f"| {s['objects']} | {s['objects_detected']} | {s['views']} | {_pct(s['view_detection_rate'])} % | "
             f"{_num(s['agreement_median'])} / {_num(s['agreement_mean'])} | {_pct(s['modal_correct_share'])} % / "
             f"{_pct(s['modal_correct_share_detected'])} % | {_pct(s['view_accuracy'])} % | {_num(s['entropy_median'], 3)} |", "",
             "View agreement: per object, the share of its detected views whose class is its modal (most frequent) "
             "predicted class. Modal class right: share of objects whose modal class is the true class (never-detected "
             "objects count as wrong in *all*). View accuracy: detected views whose class is the true class.", "",
             "## Per class", "", "| class | objects | detection rate (median) | agreement (median) | modal right | entropy (median) |",
             "|---|---:|---:|---:|---:|---:|"]
    for name, c in doc["per_class"].items():
        lines.append(f"| {name} | {c['objects']} | {_pct(c['detection_rate_median'])} % | {_num(c['agreement_median'])} | "
                     f"{_pct(c['modal_correct_share'])} % | {_num(c['entropy_median'], 3)} |")
    lines.append("")
    for f, rows in doc["factors"].items():
        lines += [f"## By {FACTOR_TITLES[f]}", "",
                  f"(known for {_pct(doc['factors_known'].get(f))} % of the views)", "",
                  "| bin | views | objects | detection rate (%) | agreement (%) | accuracy (%) |", "|---|---:|---:|---:|---:|---:|"]
        for r in rows:
            lines.append(f"| {bin_label(r['lo'], r['hi'])} | {r['views']} | {r['objects']} | {_pct(r['detection_rate'])} | "
                         f"{_pct(r['agreement'])} | {_pct(r['accuracy'])} |")
        lines.append("")
    lines += ["## Objects", "", "| object | class | views | detected | modal class | agreement | entropy | predicted (views) |",
              "|---:|---|---:|---:|---|---:|---:|---|"]
    for o in doc["objects"]:
        pred = ", ".join(f"{k} {v}" for k, v in sorted(o.get("predicted", {}).items(), key=lambda kv: -kv[1])) or "-"
        lines.append(f"| {o['object_id']} | {o['class']} | {o['views']} | {o['detected']} | {o['modal_class'] or '-'}"
                     f"{'' if o['modal_correct'] or not o['modal_class'] else ' (wrong)'} | {_num(o['agreement'])} | "
                     f"{_num(o['entropy'], 3)} | {pred} |")
    lines.append("")
    if doc.get("notes"):
        lines += ["## Notes", ""] + [f"- {n}" for n in doc["notes"]] + [""]
    lines += [f"Written by lookaround {__version__}; every number is in `agreement.json`.", ""]
    return "\n".join(lines)


def check_report_dir(out: Path | str, overwrite: bool, name: str = "agreement.json", fmt: str = FORMAT) -> Path:
    """Refuse to write into a folder that holds anything but an earlier report of this kind (unless ``overwrite``).

    Raises:
        OutputExistsError: naming the folder and what to do.
    """
    p = Path(out)
    if p.exists() and not p.is_dir():
        raise OutputExistsError(f"`out` {p}: is a file, not a folder; choose another `out`")
    if p.is_dir() and any(not q.name.startswith(".") for q in p.iterdir()):
        try:
            own = json.loads((p / name).read_text()).get("format") == fmt
        except (OSError, ValueError, AttributeError):
            own = False
        if not own:
            raise OutputExistsError(f"{p}: holds files that are not a lookaround {fmt} report; "
                                    "choose another `out` (a new or empty folder)")
        if not overwrite:
            raise OutputExistsError(f"{p}: output exists (a {fmt} report); choose another `out` or pass `overwrite=True` to replace it")
    return p


def write_agreement_report(result: AgreementResult, out: Path | str, overwrite: bool = False) -> dict[str, Path]:
    """Write ``agreement.json``, ``agreement.md`` and ``agreement.png`` into ``out`` (each atomically).

    Raises:
        OutputExistsError: ``out`` holds something else, or an earlier report without ``overwrite``.
    """
    from lookaround_cli.io.atomic import write_bytes_atomic, write_json_atomic
    from lookaround_cli.viz.agreement import plot_factor_breakdown

    out = check_report_dir(out, overwrite)
    out.mkdir(parents=True, exist_ok=True)
    doc = result.to_dict()
    paths = {"json": out / "agreement.json", "markdown": out / "agreement.md", "png": out / "agreement.png"}
    write_bytes_atomic(paths["png"], plot_factor_breakdown(doc["factors"], title=f"view agreement: {_name(doc)}"))
    write_bytes_atomic(paths["markdown"], markdown_report(doc).encode())
    write_json_atomic(paths["json"], doc)  # last: its presence marks a complete report
    return paths


def _name(doc: dict[str, Any]) -> str:
    d = doc["inputs"].get("detections")
    return str(d.get("name") if isinstance(d, dict) else d)
