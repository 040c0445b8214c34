"""``lookaround label``: detections -> voxel map -> instances -> pseudo-labels (COCO JSON).

For the map methods (``reconciliation``, ``seal``), per map group (an episode, or the whole
dataset with ``map_per = "dataset"``):

1. every frame's detections go into a :class:`SemanticVoxelMap` (one pass over the frames);
2. the map's 26-connected same-class components are the 3D instances; each gets a dataset-wide
   id (the groups' instances are numbered one after the other), its consistent probabilities and
   its disagreement (entropy);
3. every instance is projected into every frame of the group with the occlusion test
   (:mod:`lookaround_cli.labeling.projection`), so frames where the detector saw nothing get
   labels too (a second pass).

``self-training`` keeps the detections above a score threshold (one pass, no map).

The output is one COCO file, written atomically, whose ``info`` records the tool version, the
method, the detection source and the resolved configuration; a summary (also in the file) and
artefacts to look at (PLY, PNG, optional rerun recording) come with it.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from lookaround_cli import __version__
from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.atomic import write_json_atomic
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.labeling.annotate import detection_annotations, ignore_annotations, projection_annotations
from lookaround_cli.labeling.config import LabelConfig
from lookaround_cli.labeling.consolidate import CoDetections, codetection_groups, merge_instances
from lookaround_cli.labeling.projection import FrameProjection, RenderSet, project_frame
from lookaround_cli.labeling.sources import GT_NAMES, DetectionSource, GroundTruth, open_source, parse_source_name
from lookaround_cli.labeling.summary import LabelSummary
from lookaround_cli.labeling.support import ViewSupport
from lookaround_cli.mapping.detections import FrameDetections, boxes_from_masks
from lookaround_cli.mapping.disagreement import instance_disagreement, topdown_disagreement
from lookaround_cli.mapping.instances import Instances, extract_instances
from lookaround_cli.mapping.voxel_map import SemanticVoxelMap

#: ``progress(stage, done, total)``.
ProgressFn = Callable[[str, int, int], None]


@dataclass
class MapGroup:
    """Frames that share one voxel map (an episode, or all frames)."""

    name: str
    frames: list[int]


@dataclass
class GroupResult:
    """The map of one group and what came of it.

    Attributes:
        name: group name.
        frames: its frame indices.
        vmap: its voxel map (None for self-training).
        instances: its instances (None for self-training).
        disagreement: (U,) instance entropies (nats).
        id_offset: dataset-wide id of the group's instance 0.
        reward: total of the top-down disagreement map.
        floor_z: estimated floor height (m, world z; None for self-training).
        view_support: (U,) view support of the kept instances (None when not computed; see
            :mod:`lookaround_cli.labeling.support`).
        artefacts: name -> file.
    """

    name: str
    frames: list[int]
    vmap: SemanticVoxelMap | None = None
    instances: Instances | None = None
    disagreement: np.ndarray | None = None
    id_offset: int = 0
    reward: float = 0.0
    floor_z: float | None = None
    view_support: np.ndarray | None = None
    artefacts: dict[str, str] = field(default_factory=dict)


@dataclass
class LabelResult:
    """The outcome of :func:`run_label`.

    Attributes:
        out: the COCO file written.
        coco: its content.
        summary: the summary (also in ``coco["info"]["summary"]``).
        groups: per map group results.
        artefacts_dir: where the artefacts went (None when disabled).
        summary_path: the summary JSON next to the output.
    """

    out: Path
    coco: dict
    summary: LabelSummary
    groups: list[GroupResult]
    artefacts_dir: Path | None
    summary_path: Path


#: one frame's ignore-region candidates: (N, 4) xywh px boxes, (N,) classes 1..K, (N,) scores and
#: (N,) int64 map instance ids (0 for an unsure detection, else the instance it demotes)
LowBoxes = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def map_groups(dataset: Dataset, per: str) -> list[MapGroup]:
    """The frames of each map: one group per episode (``per="episode"``) or one in all."""
    if per == "dataset":
        return [MapGroup("all", list(range(len(dataset))))]
    groups: dict[str, list[int]] = {}
    for r in dataset.records:
        groups.setdefault(r.episode, []).append(r.index)
    return [MapGroup(k, v) for k, v in groups.items()]


def default_artefacts_dir(dataset: Dataset, out: Path) -> Path:
    """``DATASET/maps/<output stem>`` when the output lies in the dataset, else ``<output stem>_maps`` beside it."""
    out = Path(out).resolve()
    root = Path(dataset.root).resolve()
    try:
        out.relative_to(root)
        return root / "maps" / out.stem
    except ValueError:
        return out.parent / f"{out.stem}_maps"


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name) or "_"


def _xywh(dets: FrameDetections) -> np.ndarray:
    b = dets.boxes if dets.boxes is not None else boxes_from_masks(dets.masks)
    if len(dets) == 0:
        return np.zeros((0, 4))
    return np.stack([b[:, 0], b[:, 1], b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]], axis=1).astype(np.float64)


class _Timer:
    def __init__(self) -> None:
        self.t: dict[str, float] = {}

    def add(self, key: str, dt: float) -> None:
        self.t[key] = self.t.get(key, 0.0) + dt


def _sample_frames(n: int, k: int) -> set[int]:
    if k <= 0 or n == 0:
        return set()
    return {int(i) for i in np.unique(np.round(np.linspace(0, n - 1, min(k, n))).astype(int))}


def _z_up_view(ds: Dataset, cfg: LabelConfig) -> tuple[Dataset, str | None]:
    """The dataset with its poses in a z-up world (see ``geometry/up_axis.py``); self-training needs no map."""
    from lookaround_cli.geometry.up_axis import z_up_view

    if cfg.method == "self-training":
        return ds, None
    return z_up_view(ds)


def _floor_height(ds: Dataset, z_lows: list[float]) -> float:
    """Floor height (m, world z): the dataset's ``floor_z`` metadata when it has one, else estimated."""
    given = ds.meta.get("floor_z")
    if isinstance(given, (int, float)) and np.isfinite(given):
        return float(given)
    return _estimate_floor(z_lows)


def _estimate_floor(z_lows: list[float]) -> float:
    """Floor height (m): the 10th percentile over frames of each frame's 2nd-percentile point height."""
    z = np.asarray(z_lows, np.float64)
    z = z[np.isfinite(z)]
    return float(np.percentile(z, 10)) if z.size else 0.0


def run_label(dataset: Dataset | Path | str, detections: str | DetectionSource, out: Path | str, config: LabelConfig | None = None, *,
              overwrite: bool = False, artefacts_dir: Path | str | None = None, rerun: bool = False,
              progress: ProgressFn | None = None) -> LabelResult:
    """Make pseudo-labels for a dataset.

    Args:
        dataset: the dataset (or its folder).
        detections: ``gt``, ``gt-noisy[:SEED]`` or a detection cache name under ``DATASET/detections/``;
            or a :class:`DetectionSource` object.
        out: the COCO JSON to write (relative paths are relative to the dataset folder).
        config: labelling configuration (method included); defaults when None.
        overwrite: replace an existing output.
        artefacts_dir: where PLY/PNG/map files go (default: :func:`default_artefacts_dir`).
        rerun: also write a rerun recording ``labels.rrd`` into the artefacts folder.
        progress: ``progress(stage, done, total)`` callback.

    Returns:
        The result (file, content, summary).

    Raises:
        InputError: bad inputs (missing detections or ground truth, class mismatch...).
        OutputExistsError: ``out`` exists and ``overwrite`` is false.
    """
    t_start = time.perf_counter()
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    cfg = config or LabelConfig()
    out = Path(out)
    if not out.is_absolute():
        out = ds.root / out
    if out.exists() and not overwrite:
        raise OutputExistsError(f"{out}: output exists; choose another --out or pass --overwrite")
    if out.suffix.lower() != ".json":
        raise InputError(f"{out}: the output must be a .json file")
    if len(ds) == 0:
        raise InputError(f"{ds.root}: the dataset has no frames")
    ds, up_note = _z_up_view(ds, cfg)
    if rerun:
        from lookaround_cli.viz.rerun_rec import require_rerun

        require_rerun()
    notes: list[str] = [up_note] if up_note else []
    # Classes: the config's, else the detections' (the paper's six for ground truth).
    from lookaround_cli.classes import DEFAULT_TASK_CLASSES

    tentative = tuple(cfg.classes) if cfg.classes else DEFAULT_TASK_CLASSES
    is_gt_source = isinstance(detections, str) and parse_source_name(detections)[0] in GT_NAMES

    def load_gt(classes: tuple[str, ...]) -> GroundTruth | None:
        # Ground truth is needed by the gt sources; for the others it only gives the quality numbers.
        try:
            return GroundTruth.load(ds, classes)
        except InputError as e:
            if is_gt_source:
                raise
            notes.append(f"ground truth not used for precision/recall: {e}")
            return None

    gt = load_gt(tentative)
    if isinstance(detections, str):
        source = open_source(ds, detections, cfg.classes, cfg.gt_confidence, cfg.noise, gt)
    else:
        source = detections
    classes = tuple(source.class_names)
    if gt is not None and tuple(gt.classes) != classes:
        gt = load_gt(classes)
    if gt is not None:
        notes.extend(gt.notes)
    cfg = cfg.updated({"classes": list(classes)})
    K = len(classes)
    art_dir = Path(artefacts_dir) if artefacts_dir is not None else default_artefacts_dir(ds, out)
    want_art = cfg.artefacts
    groups = map_groups(ds, cfg.map_per)
    samples: set[int] = set()  # the sample pictures' frames are chosen at the end, among the labelled ones
    recorder = None
    if rerun:
        from lookaround_cli.viz.rerun_rec import RerunRecorder

        recorder = RerunRecorder(art_dir / "labels.rrd", classes)
    timer = _Timer()
    images = [coco_io.make_image(r.index + 1, ds.cameras[r.camera].width, ds.cameras[r.camera].height, r.rgb,
                                 frame_id=r.id, frame_index=r.index, episode=r.episode, stamp_ns=r.stamp_ns)
              for r in ds.records]
    annotations: list[dict] = []
    n_raw = np.zeros(len(ds), np.int64)
    n_lab = np.zeros(len(ds), np.int64)
    raw_boxes: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    sample_raw: dict[int, FrameDetections] = {}
    sample_lab: dict[int, list[dict]] = {}
    threshold = cfg.map_score_threshold if cfg.uses_map else cfg.self_training_threshold
    results: list[GroupResult] = []
    next_instance = 1
    merged = dropped = 0
    support_pass = cfg.uses_map and cfg.min_view_support is not None
    total = len(ds) * ((3 if support_pass else 2) if cfg.uses_map else 1)
    done_map = done_support = done_proj = 0
    # detections below the threshold, kept for the ignore regions
    # (boxes, classes, scores, instance ids: 0 for a detection, else the map instance it demotes)
    low_boxes: dict[int, LowBoxes] = {}

    def unsure(i: int, dets: FrameDetections, keep: np.ndarray, xywh: np.ndarray) -> None:
        if cfg.ignore_score_threshold is None:
            return
        low = ~keep & (dets.scores >= cfg.ignore_score_threshold)
        if low.any():
            low_boxes[i] = (xywh[low], dets.labels[low], dets.scores[low], np.zeros(int(low.sum()), np.int64))

    try:
        for g in groups:
            gr = GroupResult(g.name, g.frames)
            results.append(gr)
            if not cfg.uses_map:
                for i in g.frames:
                    t0 = time.perf_counter()
                    dets = source.get(i)
                    timer.add("detections_s", time.perf_counter() - t0)
                    keep = dets.scores >= threshold
                    n_raw[i] = int(keep.sum())
                    xywh = _xywh(dets)
                    raw_boxes[i] = (xywh[keep], dets.labels[keep], dets.scores[keep])
                    unsure(i, dets, keep, xywh)
                    t0 = time.perf_counter()
                    anns = detection_annotations(dets, threshold, i + 1, len(annotations) + 1, next_instance)
                    timer.add("annotate_s", time.perf_counter() - t0)
                    next_instance += len(anns)
                    annotations.extend(anns)
                    n_lab[i] = len(anns)
                    if i in samples:
                        sample_raw[i], sample_lab[i] = dets.select(keep), anns
                    if recorder is not None:
                        _record(recorder, ds, i, anns, classes)
                    done_proj += 1
                    if progress:
                        progress("self-training", done_proj, total)
                continue
            # Pass 1: the map.
            vmap = SemanticVoxelMap(K, cfg.map)
            codet = CoDetections(cfg.map) if cfg.merge_codetected else None
            z_lows: list[float] = []
            cache: dict[int, np.ndarray] = {}
            depth: np.ndarray | None  # in pass 2, None for a reused projection whose depth is not needed
            proj: FrameProjection | None
            budget = cfg.depth_cache_mb * 2**20
            for i in g.frames:
                t0 = time.perf_counter()
                depth = ds.load_depth(i)
                timer.add("read_depth_s", time.perf_counter() - t0)
                if depth.nbytes <= budget:
                    cache[i] = depth
                    budget -= depth.nbytes
                t0 = time.perf_counter()
                dets = source.get(i, depth)
                timer.add("detections_s", time.perf_counter() - t0)
                keep = dets.scores >= threshold
                n_raw[i] = int(keep.sum())
                xywh = _xywh(dets)
                raw_boxes[i] = (xywh[keep], dets.labels[keep], dets.scores[keep])
                unsure(i, dets, keep, xywh)
                if i in samples:
                    sample_raw[i] = dets.select(keep)
                t0 = time.perf_counter()
                used = dets if keep.all() else dets.select(keep)
                vmap.add_frame(depth, ds.intrinsics(i), ds.records[i].T_world_cam, used)
                timer.add("map_update_s", time.perf_counter() - t0)
                if codet is not None:
                    t0 = time.perf_counter()
                    codet.add_frame(depth, ds.intrinsics(i), ds.records[i].T_world_cam, used)
                    timer.add("codetection_s", time.perf_counter() - t0)
                z_lows.append(_frame_low_height(depth, ds.intrinsics(i), ds.records[i].T_world_cam))
                done_map += 1
                if progress:
                    progress("map", done_map + done_support + done_proj, total)
            t0 = time.perf_counter()
            floor_z = _floor_height(ds, z_lows)
            gr.floor_z = floor_z
            inst = extract_instances(vmap, min_height=None if cfg.floor_clearance is None
                                     else floor_z + cfg.floor_clearance)
            if codet is not None:
                grouping = codetection_groups(inst, *codet.arrays(), min_ratio=cfg.merge_min_ratio)
                inst = merge_instances(vmap, inst, grouping.groups, cfg.merge_rule)
                merged += grouping.merges
            # The map's disagreement (the paper's reward) is over all of its instances.
            gr.reward = topdown_disagreement(inst, instance_disagreement(inst), cell=cfg.map.topdown_cell).total() \
                if len(inst) else 0.0
            rs = RenderSet.from_instances(inst)
            timer.add("instances_s", time.perf_counter() - t0)

            def project(i: int, rs: RenderSet, last: bool) -> tuple[np.ndarray, FrameProjection]:
                t0 = time.perf_counter()
                depth = cache.pop(i, None) if last else cache.get(i)  # noqa: B023  (called within this group's iteration)
                if depth is None:
                    depth = ds.load_depth(i)
                timer.add("read_depth_s", time.perf_counter() - t0)
                intr = ds.intrinsics(i)
                t0 = time.perf_counter()
                proj = project_frame(rs, depth, intr, ds.records[i].T_world_cam,
                                     min_area=cfg.min_area_px(intr.height, intr.width),
                                     depth_tolerance=cfg.depth_tolerance, depth_tolerance_rel=cfg.depth_tolerance_rel,
                                     invalid_depth=cfg.invalid_depth, splat_scale=cfg.splat_scale, near=cfg.near)
                timer.add("project_s", time.perf_counter() - t0)
                timer.add("projections", 1)  # frames projected (the support pass's reused ones count once)
                return depth, proj

            reuse: dict[int, FrameProjection] = {}
            if support_pass and len(inst):
                # Support pass: project once to count each instance's views and supported views,
                # then drop the unsupported instances. Pass 2 projects again the frames that a
                # dropped instance touched (a splat in the image or a membership pixel: it may hide
                # something there) and reuses the others' projections, renumbered (without their
                # label images, which only the rerun recording needs).
                support = ViewSupport(len(inst), cfg.support_iou)
                for i in g.frames:
                    _, proj = project(i, rs, last=False)
                    support.add_frame(proj.ids, proj.boxes, raw_boxes[i][0])
                    if recorder is None:
                        reuse[i] = dataclasses.replace(proj, labels=None)
                    done_support += 1
                    if progress:
                        progress("view support", done_map + done_support + done_proj, total)
                assert cfg.min_view_support is not None  # support_pass
                keep = support.keep(cfg.min_view_support)
                gr.view_support = support.ratio()[keep]
                if not keep.all():
                    dropped += int((~keep).sum())
                    gone = np.flatnonzero(~keep)
                    row = np.cumsum(keep) - 1  # old instance row -> new row
                    for i in list(reuse):
                        if _dropped_touch(reuse[i], gone):
                            del reuse[i]
                        else:
                            reuse[i] = dataclasses.replace(reuse[i], ids=row[reuse[i].ids], touched=None)
                    inst = inst.subset(keep)
                    rs = RenderSet.from_instances(inst)
            elif support_pass:
                done_support += len(g.frames)
            ent = instance_disagreement(inst)
            gr.vmap, gr.instances, gr.disagreement, gr.id_offset = vmap, inst, ent, next_instance
            ids = np.arange(len(inst), dtype=np.int64) + next_instance
            next_instance += len(inst)
            occ = None
            if want_art:
                occ = _occupancy(ds, g.frames, floor_z)
            # Pass 2: projection into every frame of the group.
            for i in g.frames:
                proj = reuse.pop(i, None)
                if proj is None:
                    depth, proj = project(i, rs, last=True)
                else:
                    depth = cache.pop(i, None)
                    if depth is None and occ is not None:
                        depth = ds.load_depth(i)
                intr = ds.intrinsics(i)
                T = ds.records[i].T_world_cam
                t0 = time.perf_counter()
                anns = projection_annotations(proj, inst.classes, inst.mean_probs, ids, i + 1, len(annotations) + 1,
                                              cfg.soft_targets)
                if cfg.min_label_score is not None and anns:
                    anns = _demote_unsure(anns, cfg.min_label_score, i, low_boxes, len(annotations) + 1)
                timer.add("annotate_s", time.perf_counter() - t0)
                annotations.extend(anns)
                n_lab[i] = len(anns)
                if occ is not None:
                    assert depth is not None  # loaded above whenever the occupancy map needs it
                    occ.integrate(depth, intr, T)
                if i in samples:
                    sample_lab[i] = anns
                    sample_raw.setdefault(i, FrameDetections.empty(intr.height, intr.width, K))
                if recorder is not None:
                    _record(recorder, ds, i, anns, classes, proj)
                done_proj += 1
                if progress:
                    progress("pseudo-labels", done_map + done_support + done_proj, total)
            if recorder is not None and len(inst):
                recorder.log_map(g.name, inst.voxel_centres(), inst.classes[inst.voxel_instance()], inst.voxel_size)
            if want_art:
                t0 = time.perf_counter()
                gdir = art_dir / _safe(g.name) if len(groups) > 1 else art_dir
                gr.artefacts = _map_artefacts(gdir, ds, g, vmap, inst, ent, ids, classes, cfg, occ, gr.view_support)
                timer.add("artefacts_s", time.perf_counter() - t0)
    except BaseException:
        if recorder is not None:
            recorder.abort()
        raise
    ignored = _ignore_regions(low_boxes, annotations)
    demoted = [a for a in ignored if "from_instance" in a]
    # Summary.
    summary = LabelSummary(method=cfg.method, detections=source.name, frames=len(ds), episodes=len(groups))
    summary.labels = len(annotations)
    summary.ignore_regions = len(ignored)
    if cfg.ignore_score_threshold is not None:
        summary.notes.append(f"ignore regions: {len(ignored) - len(demoted)} unlabelled detection(s) scoring {cfg.ignore_score_threshold:g} to "
                             f"{threshold:g}, written as crowd annotations (ignore_score_threshold)")
    summary.labels_per_frame = LabelSummary.per_frame_stats(n_lab)
    per_class = np.bincount(np.array([a["category_id"] for a in annotations], np.int64), minlength=K + 1)
    summary.labels_per_class = {c: int(per_class[k + 1]) for k, c in enumerate(classes)}
    summary.frames_labelled = int((n_lab > 0).sum())
    summary.frames_with_detections = int((n_raw > 0).sum())
    summary.frames_gained = int(((n_lab > 0) & (n_raw == 0)).sum())
    summary.frames_lost = int(((n_lab == 0) & (n_raw > 0)).sum())
    if cfg.uses_map:
        all_cls = np.concatenate([r.instances.classes for r in results if r.instances is not None] or [np.zeros(0, np.int64)])
        all_ent = np.concatenate([r.disagreement for r in results if r.disagreement is not None] or [np.zeros(0)])
        cnt = np.bincount(all_cls, minlength=K + 1)
        summary.instances = int(all_cls.size)
        summary.instances_per_class = {c: int(cnt[k + 1]) for k, c in enumerate(classes)}
        summary.mean_disagreement = float(all_ent.mean()) if all_ent.size else None
        summary.reward = {r.name: float(r.reward) for r in results}
        if support_pass:
            summary.notes.append(f"view support: {dropped} instance(s) dropped, seen with a detection in fewer than "
                                 f"{cfg.min_view_support:.0%} of the frames they project into (min_view_support)")
        if cfg.min_label_score is not None:
            summary.notes.append(f"label score: {len({a['from_instance'] for a in demoted})} instance(s) with a consistent "
                                 f"probability of their class below {cfg.min_label_score:g} written as {len(demoted)} "
                                 "ignore region(s) instead of labels (min_label_score)")
        if cfg.merge_codetected:
            summary.notes.append(f"co-detection merge: {merged} instance(s) merged into touching ones "
                                 f"(merge_codetected = false keeps the paper's same-class components)")
    info: dict[str, Any] = {
        "description": f"lookaround pseudo-labels ({cfg.method})",
        "version": __version__, "tool": f"lookaround {__version__}",
        "date_created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "method": cfg.method, "soft_targets": cfg.soft_targets, "detections": source.describe(),
        "dataset": str(ds.root), "config": cfg.to_dict(),
        "instance_ids": {r.name: [r.id_offset, r.id_offset + (len(r.instances) if r.instances is not None else 0)] for r in results}
        if cfg.uses_map else "one per annotation",
    }
    coco = coco_io.make_coco(images, annotations + ignored, classes, info)
    if gt is not None:
        from lookaround_cli.evaluation.label_quality import label_quality

        raw_anns: list[dict[str, Any]] = []
        for i, (b, lab, s) in raw_boxes.items():
            for k in range(len(lab)):
                raw_anns.append({"id": len(raw_anns) + 1, "image_id": i + 1, "category_id": int(lab[k]),
                                 "bbox": [float(x) for x in b[k]], "score": float(s[k]), "iscrowd": 0, "area": float(b[k][2] * b[k][3])})
        raw_coco = coco_io.make_coco(images, raw_anns, classes)
        q_raw = label_quality(gt.coco, raw_coco, 0.5)
        q_lab = label_quality(gt.coco, coco, 0.5)
        summary.quality = {"iou": 0.5, "ground_truth": str(gt.path), "raw": q_raw.to_dict(), "labels": q_lab.to_dict()}
    t0 = time.perf_counter()
    if want_art:
        sample_raw, sample_lab = _label_samples(ds, source, annotations, n_lab, cfg.viz_samples, threshold, K)
    samples_written = _sample_pictures(art_dir, ds, sample_raw, sample_lab, classes, cfg.method) if want_art else []
    timer.add("artefacts_s", time.perf_counter() - t0)
    if recorder is not None:
        recorder.close()
        notes.append(f"rerun recording: {recorder.path}")
    summary.notes = summary.notes + notes
    t0 = time.perf_counter()
    summary.timing = dict(timer.t)
    summary.timing["total_s"] = time.perf_counter() - t_start
    summary.timing["fps"] = len(ds) / max(summary.timing["total_s"], 1e-9)
    for key, n in (("map_update_s", done_map), ("project_s", done_proj)):
        if timer.t.get(key):
            summary.timing[key.replace("_s", "_fps")] = n / timer.t[key]
    coco["info"]["summary"] = summary.to_dict()
    if samples_written:
        coco["info"]["samples"] = [str(p) for p in samples_written]
    coco_io.save_coco(out, coco)
    summary_path = out.with_name(out.stem + ".summary.json")
    summary.timing["write_s"] = time.perf_counter() - t0
    write_json_atomic(summary_path, {"output": str(out), "artefacts": str(art_dir) if want_art else None,
                                     "groups": {r.name: r.artefacts for r in results}, **summary.to_dict()})
    return LabelResult(out, coco, summary, results, art_dir if want_art else None, summary_path)


def _dropped_touch(proj: FrameProjection, gone: np.ndarray) -> bool:
    """Whether a support-pass projection may change when the instances ``gone`` (rows) are dropped.

    It cannot when none of them touched it: the remaining splats are the same (the z-buffer keys
    keep their order under the renumbering), and the membership lookup of the remaining instances
    answers as before wherever the old one answered with a remaining instance or none.
    """
    return proj.touched is None or bool(np.isin(gone, proj.touched).any())


def _demote_unsure(anns: list[dict], min_score: float, i: int,
                   low_boxes: dict[int, LowBoxes], first_id: int) -> list[dict]:
    """Keep the annotations scoring ``min_score`` or more; add the others' boxes to frame ``i``'s
    ignore-region candidates (with the instance id, so that the summary can count them).

    Returns:
        The kept annotations, renumbered from ``first_id``.
    """
    keep = [a for a in anns if a["score"] >= min_score]
    low = [a for a in anns if a["score"] < min_score]
    if low:
        b = np.array([a["bbox"] for a in low], np.float64)
        c = np.array([a["category_id"] for a in low], np.int64)
        sc = np.array([a["score"] for a in low], np.float64)
        inst = np.array([a["instance_id"] for a in low], np.int64)
        new = (b, c, sc, inst)
        low_boxes[i] = cast(LowBoxes, tuple(np.concatenate([o, n]) for o, n in zip(low_boxes[i], new))) if i in low_boxes else new
    for k, a in enumerate(keep):
        a["id"] = first_id + k
    return keep


def _ignore_regions(low_boxes: dict[int, LowBoxes], annotations: list[dict]) -> list[dict]:
    """Crowd annotations for the unsure detections of each frame (ids after the labels')."""
    if not low_boxes:
        return []
    by_image: dict[int, list[list[float]]] = {}
    for a in annotations:
        by_image.setdefault(int(a["image_id"]), []).append(a["bbox"])
    out: list[dict] = []
    for i in sorted(low_boxes):
        b, lab, sc, inst = low_boxes[i]
        lb = np.asarray(by_image.get(i + 1, []), np.float64).reshape(-1, 4)
        out.extend(ignore_annotations(b, lab, sc, lb, i + 1, len(annotations) + len(out) + 1, instance_ids=inst))
    return out


def _frame_low_height(depth: np.ndarray, intr, T: np.ndarray, stride: int = 16) -> float:
    """2nd percentile of the world height of a sparse sample of the frame's points (floor estimate)."""
    d = depth[::stride, ::stride]
    v, u = np.nonzero(d > 0)
    if v.size < 10:
        return float("nan")
    z = d[v, u].astype(np.float64)
    pc = np.stack([(u * stride - intr.cx) / intr.fx * z, (v * stride - intr.cy) / intr.fy * z, z], axis=1)
    wz = pc @ np.asarray(T)[2, :3] + np.asarray(T)[2, 3]
    return float(np.percentile(wz, 2))


def _occupancy(ds: Dataset, frames: list[int], floor_z: float):
    try:
        from lookaround_cli.mapping.occupancy import OccupancyGrid
    except Exception:  # pragma: no cover - occupancy is an optional artefact
        return None
    xy = ds.records[frames[0]].T_world_cam[:2, 3]
    return OccupancyGrid(center=(float(xy[0]), float(xy[1])), floor_z=float(floor_z if np.isfinite(floor_z) else 0.0))


def _map_artefacts(gdir: Path, ds: Dataset, g: MapGroup, vmap: SemanticVoxelMap, inst: Instances, ent: np.ndarray,
                   ids: np.ndarray, classes: tuple[str, ...], cfg: LabelConfig, occ,
                   support: np.ndarray | None) -> dict[str, str]:
    from lookaround_cli.viz.maps import export_voxel_plys, save_occupancy_png, save_topdown_png

    out: dict[str, str] = {}
    gdir.mkdir(parents=True, exist_ok=True)
    vmap.save(gdir / "voxel_map.npz")
    out["voxel_map"] = str(gdir / "voxel_map.npz")
    if len(vmap):
        for k, p in export_voxel_plys(vmap, inst, ent, gdir, ids).items():
            out[f"ply_{k}"] = str(p)
    traj = np.stack([ds.records[i].T_world_cam[:2, 3] for i in g.frames])
    td = topdown_disagreement(inst, ent, cell=cfg.map.topdown_cell)
    out["topdown_disagreement"] = str(save_topdown_png(
        td.values, td.origin, td.cell, gdir / "disagreement_topdown.png",
        f"top-down disagreement, {g.name} (total {td.total():.1f})", "sum of instance entropies (nats)",
        trajectory_xy=traj))
    if occ is not None:
        out["occupancy"] = str(save_occupancy_png(occ.explored, occ.obstacle, occ.origin, occ.cell_m, gdir / "occupancy.png",
                                                  f"explored / obstacles from depth, {g.name}", trajectory_xy=traj))
    rows = []
    for u in range(len(inst)):
        rows.append({"instance_id": int(ids[u]), "class": classes[int(inst.classes[u]) - 1], "category_id": int(inst.classes[u]),
                     "disagreement": float(ent[u]), "class_probs": [float(x) for x in inst.mean_probs[u]],
                     "observations": int(inst.obs_count[u]), "voxels": int(inst.voxel_count[u]),
                     "centroid": [float(x) for x in inst.centroid[u]], "aabb_min": [float(x) for x in inst.aabb_min[u]],
                     "aabb_max": [float(x) for x in inst.aabb_max[u]],
                     "view_support": None if support is None else float(support[u])})
    write_json_atomic(gdir / "instances.json", {"group": g.name, "voxel_size": inst.voxel_size, "instances": rows})
    out["instances"] = str(gdir / "instances.json")
    return out


def _label_samples(ds: Dataset, source: DetectionSource, annotations: list[dict], n_lab: np.ndarray, k: int,
                   threshold: float, K: int) -> tuple[dict[int, FrameDetections], dict[int, list[dict]]]:
    """The frames the sample pictures show: up to ``k`` frames *with* labels, spread over the run
    (evenly spaced frames of the whole run often had none), with the detector's view of each.

    Returns:
        ``(raw, labels)``: per chosen frame index, its detections above ``threshold`` and its
        labels (ignore regions left out).
    """
    labelled = np.flatnonzero(n_lab > 0)
    pool = labelled if labelled.size else np.arange(len(n_lab))
    chosen = sorted({int(pool[j]) for j in _sample_frames(len(pool), k)})
    labs: dict[int, list[dict]] = {i: [] for i in chosen}
    for a in annotations:
        i = int(a["image_id"]) - 1
        if i in labs and not a.get("iscrowd"):
            labs[i].append(a)
    raw: dict[int, FrameDetections] = {}
    for i in chosen:
        dets = source.get(i)
        raw[i] = dets.select(dets.scores >= threshold)
    return raw, labs


def _sample_pictures(art_dir: Path, ds: Dataset, raw: dict[int, FrameDetections], labs: dict[int, list[dict]],
                     classes: tuple[str, ...], method: str) -> list[Path]:
    from lookaround_cli.viz.overlay import save_png, side_by_side

    paths = []
    for i in sorted(labs):
        anns = labs[i]
        intr = ds.intrinsics(i)
        rgb = ds.load_rgb(i)
        masks = coco_io.rles_to_masks([a["segmentation"] for a in anns], intr.height, intr.width)
        boxes = np.array([a["bbox"] for a in anns], np.float64).reshape(-1, 4)
        cls = np.array([a["category_id"] for a in anns], np.int64)
        texts = [f"{classes[a['category_id'] - 1]} #{a['instance_id']} {a['score']:.2f}" for a in anns]
        img = side_by_side(rgb, raw.get(i, FrameDetections.empty(intr.height, intr.width, len(classes))), masks, boxes, cls,
                           texts, classes, "detector", method)
        paths.append(save_png(art_dir / "samples" / f"frame_{i:06d}.png", img))
    return paths


def _record(recorder, ds: Dataset, i: int, anns: list[dict], classes: tuple[str, ...], proj: FrameProjection | None = None) -> None:
    intr = ds.intrinsics(i)
    rec = ds.records[i]
    cls_img = np.zeros((intr.height, intr.width), np.uint16)
    if proj is not None and proj.labels is not None and len(proj):
        # Map labels (instance rows) to classes through the annotations' order (= proj.ids order).
        lut = np.zeros(int(proj.ids.max()) + 2, np.uint16)
        lut[proj.ids + 1] = [a["category_id"] for a in anns]
        cls_img = lut[proj.labels + 1]
    else:
        for a in anns:
            cls_img[coco_io.rle_to_mask(a["segmentation"])] = a["category_id"]
    boxes = np.array([a["bbox"] for a in anns], np.float64).reshape(-1, 4)
    texts = [f"{classes[a['category_id'] - 1]} #{a['instance_id']}" for a in anns]
    recorder.log_frame(i, rec.stamp_ns, intr, rec.T_world_cam, ds.root / rec.rgb, cls_img, boxes,
                       np.array([a["category_id"] for a in anns], np.int64), texts)


def load_labels(path: Path | str) -> dict:
    """Read a pseudo-label file written by :func:`run_label` (a COCO JSON with the extras).

    Raises:
        InputError: not a COCO file.
    """
    coco = coco_io.load_coco(path)
    if not isinstance(coco.get("info"), dict) or "method" not in coco["info"]:
        raise InputError(f"{path}: a COCO file, but not one written by `lookaround label` (no info.method)")
    return coco


__all__ = ["GroupResult", "LabelResult", "MapGroup", "default_artefacts_dir", "load_labels", "map_groups", "run_label"]
