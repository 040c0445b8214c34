"""``lookaround label``: detections -> voxel map -> instances -> pseudo-labels (COCO JSON).

The method of ``LabelConfig.method`` (a :class:`~lookaround_cli.labeling.methods.base.LabelMethod`
from :mod:`lookaround_cli.labeling.methods.registry`) says whether a map is built, which detections
count and how a frame is annotated. For the map methods (``reconciliation``, ``seal``), per map
group (an episode, or the whole dataset with ``map_per = "dataset"``), in stages over the group's
:class:`_GroupState`:

1. :func:`_map_pass`: every frame's detections go into a :class:`SemanticVoxelMap`;
2. :func:`_instances`: the map's 26-connected same-class components are the 3D instances (merged
   by co-detection when configured); each later gets a dataset-wide id (the groups' instances are
   numbered one after the other), its consistent probabilities and its disagreement (entropy);
3. :func:`_view_support_filter`: instances seen with a detection in too few of the frames they
   project into are dropped;
4. :func:`_label_frames`: every instance is projected into every frame of the group with the
   occlusion test (:mod:`lookaround_cli.labeling.projection`), so frames where the detector saw
   nothing get labels too, and the method annotates each frame;
5. :func:`_group_artefacts`: the group's files to look at.

A method without map (``self-training``) annotates each frame from its own detections
(:func:`_detection_group`). Then the ignore regions, the summary with the quality numbers
(:func:`_summarise`, :func:`_quality`) and the outputs (:func:`_write_outputs`): one COCO file,
written atomically, whose ``info`` records the tool version, the method, the detection source and
the resolved configuration; a summary (also in the file) and artefacts to look at (PLY, PNG,
optional rerun recording) come with it.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from lookaround_cli import __version__
from lookaround_cli.config_override import override
from lookaround_cli.core.detections import FrameDetections, boxes_from_masks
from lookaround_cli.detection.sources import GT_NAMES, DetectionSource, GroundTruth, open_source, parse_source_name
from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.atomic import write_json_atomic
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.labeling.annotate import ignore_annotations
from lookaround_cli.labeling.artefacts import (label_samples, map_artefacts, occupancy_grid, record_frame, safe_name,
                                               sample_pictures)
from lookaround_cli.labeling.config import LabelConfig
from lookaround_cli.labeling.consolidate import CoDetections, codetection_groups, merge_instances
from lookaround_cli.labeling.methods.base import DetectionLabelMethod, LabelMethod, MapLabelMethod
from lookaround_cli.labeling.projection import FrameProjection, RenderSet, project_frame
from lookaround_cli.labeling.summary import LabelSummary
from lookaround_cli.labeling.support import ViewSupport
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
        vmap: its voxel map (None for a method without map).
        instances: its instances (None for a method without map).
        disagreement: (U,) instance entropies (nats).
        id_offset: dataset-wide id of the group's instance 0.
        reward: total of the top-down disagreement map.
        floor_z: estimated floor height (m, world z; None for a method without map).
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


def _xywh(dets: FrameDetections) -> np.ndarray:
    b = dets.boxes if dets.boxes is not None else boxes_from_masks(dets.masks)
    if len(dets) == 0:
        return np.zeros((0, 4))
    return np.stack([b[:, 0], b[:, 1], b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]], axis=1).astype(np.float64)


class _Timer:
    """Seconds (and counts) per stage key, summed over the run (the summary's ``timing``)."""

    def __init__(self) -> None:
        self.t: dict[str, float] = {}

    def add(self, key: str, dt: float) -> None:
        self.t[key] = self.t.get(key, 0.0) + dt

    @contextmanager
    def time(self, key: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.add(key, time.perf_counter() - t0)


def _z_up_view(ds: Dataset, method: LabelMethod) -> tuple[Dataset, str | None]:
    """The dataset with its poses in a z-up world (see ``geometry/up_axis.py``); a method without map needs none."""
    from lookaround_cli.geometry.up_axis import z_up_view

    if not method.uses_map:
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


@dataclass
class _Run:
    """What every stage of one :func:`run_label` call reads and adds to (run-wide state).

    Attributes:
        ds: the dataset (z-up view for map methods).
        cfg: the resolved configuration (classes set).
        method: the labelling method.
        source: the detections.
        groups: the map groups.
        art_dir: the artefacts folder (used only when ``cfg.artefacts``).
        recorder: the rerun recorder, or None.
        progress: the progress callback, or None.
        timer: stage timings.
        annotations: the labels so far (ids consecutive from 1).
        n_raw: (N,) detections per frame at or above the method's threshold.
        n_lab: (N,) labels per frame.
        raw_boxes: frame -> (xywh boxes, classes, scores) of those detections.
        low_boxes: frame -> its ignore-region candidates.
        results: the groups done so far.
        next_instance: the next dataset-wide instance id.
        merged: instances merged into touching ones (co-detection merge).
        dropped: instances dropped by the view-support filter.
        done: frames done per pass (``map``, ``support``, ``proj``).
    """

    ds: Dataset
    cfg: LabelConfig
    method: LabelMethod
    source: DetectionSource
    groups: list[MapGroup]
    art_dir: Path
    recorder: Any = None
    progress: ProgressFn | None = None
    timer: _Timer = field(default_factory=_Timer)
    annotations: list[dict] = field(default_factory=list)
    n_raw: np.ndarray = field(init=False)
    n_lab: np.ndarray = field(init=False)
    raw_boxes: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)
    low_boxes: dict[int, LowBoxes] = field(default_factory=dict)
    results: list[GroupResult] = field(default_factory=list)
    next_instance: int = 1
    merged: int = 0
    dropped: int = 0
    done: dict[str, int] = field(default_factory=lambda: {"map": 0, "support": 0, "proj": 0})

    def __post_init__(self) -> None:
        self.n_raw = np.zeros(len(self.ds), np.int64)
        self.n_lab = np.zeros(len(self.ds), np.int64)

    @property
    def classes(self) -> tuple[str, ...]:
        assert self.cfg.classes is not None  # resolved before the run starts
        return tuple(self.cfg.classes)

    @property
    def threshold(self) -> float:
        return self.method.score_threshold(self.cfg)

    @property
    def support_pass(self) -> bool:
        return self.method.uses_map and self.cfg.min_view_support is not None

    @property
    def total(self) -> int:
        """Frame steps of the whole run (the progress bar's end)."""
        return len(self.ds) * ((3 if self.support_pass else 2) if self.method.uses_map else 1)

    def tick(self, counter: str, stage: str) -> None:
        """One frame of a pass done."""
        self.done[counter] += 1
        if self.progress:
            self.progress(stage, sum(self.done.values()), self.total)

    def take_detections(self, i: int, dets: FrameDetections) -> np.ndarray:
        """Record frame ``i``'s detections (counts, boxes, ignore-region candidates).

        Returns:
            (D,) bool: the detections at or above the method's threshold.
        """
        keep = dets.scores >= self.threshold
        self.n_raw[i] = int(keep.sum())
        xywh = _xywh(dets)
        self.raw_boxes[i] = (xywh[keep], dets.labels[keep], dets.scores[keep])
        if self.cfg.ignore_score_threshold is not None:
            low = ~keep & (dets.scores >= self.cfg.ignore_score_threshold)
            if low.any():
                self.low_boxes[i] = (xywh[low], dets.labels[low], dets.scores[low], np.zeros(int(low.sum()), np.int64))
        return keep

    def add_labels(self, i: int, anns: list[dict]) -> None:
        """Frame ``i``'s labels (ids already consecutive after the earlier ones)."""
        self.annotations.extend(anns)
        self.n_lab[i] = len(anns)


class _DepthCache:
    """Decoded depth images kept from the map pass for the projection passes, up to a byte budget."""

    def __init__(self, budget_bytes: int) -> None:
        self.budget = budget_bytes
        self.depth: dict[int, np.ndarray] = {}

    def offer(self, i: int, depth: np.ndarray) -> None:
        if depth.nbytes <= self.budget:
            self.depth[i] = depth
            self.budget -= depth.nbytes

    def take(self, i: int, last: bool) -> np.ndarray | None:
        """Frame ``i``'s depth if kept (``last``: its last use, then forgotten)."""
        return self.depth.pop(i, None) if last else self.depth.get(i)


@dataclass
class _GroupState:
    """One map group as its stages build it up.

    Attributes:
        group: the group.
        result: what the caller gets (filled in by the stages).
        vmap: the group's voxel map.
        codet: the co-detection samples (``merge_codetected``), or None.
        depth: depth images kept from the map pass.
        z_lows: per frame, the 2nd-percentile world height of its points (floor estimate).
        inst: the current instances (after extraction, merge, view-support drop).
        rs: their render set.
        reuse: frame -> support-pass projection still valid after the drop.
        ids: (U,) dataset-wide ids of the final instances.
        occ: the group's occupancy grid (artefacts only), or None.
    """

    group: MapGroup
    result: GroupResult
    vmap: SemanticVoxelMap
    codet: CoDetections | None
    depth: _DepthCache
    z_lows: list[float] = field(default_factory=list)
    inst: Instances | None = None
    rs: RenderSet | None = None
    reuse: dict[int, FrameProjection] = field(default_factory=dict)
    ids: np.ndarray | None = None
    occ: Any = None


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
    out = _check_output(ds, Path(out), overwrite)
    method = cfg.label_method
    ds, up_note = _z_up_view(ds, method)
    if rerun:
        from lookaround_cli.viz.rerun_rec import require_rerun

        require_rerun()
    notes: list[str] = [up_note] if up_note else []
    source, gt, cfg = _open_detections(ds, detections, cfg, notes)
    art_dir = Path(artefacts_dir) if artefacts_dir is not None else default_artefacts_dir(ds, out)
    recorder = None
    if rerun:
        from lookaround_cli.viz.rerun_rec import RerunRecorder

        recorder = RerunRecorder(art_dir / "labels.rrd", tuple(cfg.classes or ()))
    run = _Run(ds, cfg, method, source, map_groups(ds, cfg.map_per), art_dir, recorder, progress)
    try:
        for g in run.groups:
            gr = GroupResult(g.name, g.frames)
            run.results.append(gr)
            if method.uses_map:
                _map_group(run, g, gr)
            else:
                _detection_group(run, g)
    except BaseException:
        if recorder is not None:
            recorder.abort()
        raise
    ignored = _ignore_regions(run.low_boxes, run.annotations)
    summary = _summarise(run, ignored)
    coco = coco_io.make_coco(_images(ds), run.annotations + ignored, run.classes, _info(run))
    if gt is not None:
        summary.quality = _quality(run, gt, coco)
    return _write_outputs(run, out, coco, summary, notes, t_start)


def _check_output(ds: Dataset, out: Path, overwrite: bool) -> Path:
    """The output file (relative to the dataset), checked: absent (or ``overwrite``), ``.json``, frames to label."""
    if not out.is_absolute():
        out = ds.root / out
    if out.exists() and not overwrite:
        raise OutputExistsError(f"{out}: output exists; choose another `out` or pass `overwrite=True`")
    if out.suffix.lower() != ".json":
        raise InputError(f"{out}: the output must be a .json file")
    if len(ds) == 0:
        raise InputError(f"{ds.root}: the dataset has no frames")
    return out


def _open_detections(ds: Dataset, detections: str | DetectionSource, cfg: LabelConfig,
                     notes: list[str]) -> tuple[DetectionSource, GroundTruth | None, LabelConfig]:
    """The detection source, the ground truth (None when absent and not needed) and the config with its classes.

    Classes: the config's, else the detections' (the paper's six for ground truth). Notes about the
    ground truth go to ``notes``.
    """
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
    return source, gt, override(cfg, {"classes": list(classes)})


def _map_kind(method: LabelMethod) -> MapLabelMethod:
    assert isinstance(method, MapLabelMethod), method.name  # the registry admits no map method without the hook
    return method


def _detection_kind(method: LabelMethod) -> DetectionLabelMethod:
    assert isinstance(method, DetectionLabelMethod), method.name
    return method


def _detection_group(run: _Run, g: MapGroup) -> None:
    """A method without map: each frame annotated from its own detections."""
    ds, method = run.ds, run.method
    for i in g.frames:
        with run.timer.time("detections_s"):
            dets = run.source.get(i)
        run.take_detections(i, dets)
        with run.timer.time("annotate_s"):
            anns = _detection_kind(method).annotate_detections(dets, run.threshold, i + 1, len(run.annotations) + 1, run.next_instance)
        run.next_instance += len(anns)
        run.add_labels(i, anns)
        if run.recorder is not None:
            record_frame(run.recorder, ds, i, anns, run.classes)
        run.tick("proj", method.name)


def _map_group(run: _Run, g: MapGroup, gr: GroupResult) -> None:
    """A map method on one group: the stages in order."""
    cfg = run.cfg
    st = _GroupState(g, gr, SemanticVoxelMap(len(run.classes), cfg.map),
                     CoDetections(cfg.map) if cfg.merge_codetected else None, _DepthCache(cfg.depth_cache_mb * 2**20))
    _map_pass(run, st)
    _instances(run, st)
    _view_support_filter(run, st)
    _label_frames(run, st)
    _group_artefacts(run, st)


def _map_pass(run: _Run, st: _GroupState) -> None:
    """Pass 1: every frame's detections (at or above the threshold) into the voxel map."""
    ds, timer = run.ds, run.timer
    for i in st.group.frames:
        with timer.time("read_depth_s"):
            depth = ds.load_depth(i)
        st.depth.offer(i, depth)
        with timer.time("detections_s"):
            dets = run.source.get(i, depth)
        keep = run.take_detections(i, dets)
        intr, T = ds.intrinsics(i), ds.records[i].T_world_cam
        with timer.time("map_update_s"):
            used = dets if keep.all() else dets.select(keep)
            st.vmap.add_frame(depth, intr, T, used)
        if st.codet is not None:
            with timer.time("codetection_s"):
                st.codet.add_frame(depth, intr, T, used)
        st.z_lows.append(_frame_low_height(depth, intr, T))
        run.tick("map", "map")


def _instances(run: _Run, st: _GroupState) -> None:
    """The map's instances above the floor (merged by co-detection when configured) and the map's reward."""
    cfg = run.cfg
    with run.timer.time("instances_s"):
        floor_z = _floor_height(run.ds, st.z_lows)
        st.result.floor_z = floor_z
        inst = extract_instances(st.vmap, min_height=None if cfg.floor_clearance is None else floor_z + cfg.floor_clearance)
        if st.codet is not None:
            grouping = codetection_groups(inst, *st.codet.arrays(), min_ratio=cfg.merge_min_ratio)
            inst = merge_instances(st.vmap, inst, grouping.groups, cfg.merge_rule)
            run.merged += grouping.merges
        # The map's disagreement (the paper's reward) is over all of its instances.
        st.result.reward = topdown_disagreement(inst, instance_disagreement(inst), cell=cfg.map.topdown_cell).total() \
            if len(inst) else 0.0
        st.inst, st.rs = inst, RenderSet.from_instances(inst)


def _project(run: _Run, st: _GroupState, i: int, last: bool) -> tuple[np.ndarray, FrameProjection]:
    """Frame ``i``'s depth and the projection of the group's current instances into it."""
    cfg, ds, timer = run.cfg, run.ds, run.timer
    assert st.rs is not None  # set by _instances
    with timer.time("read_depth_s"):
        depth = st.depth.take(i, last)
        if depth is None:
            depth = ds.load_depth(i)
    intr = ds.intrinsics(i)
    with timer.time("project_s"):
        proj = project_frame(st.rs, depth, intr, ds.records[i].T_world_cam,
                             min_area=cfg.min_area_px(intr.height, intr.width),
                             depth_tolerance=cfg.depth_tolerance, depth_tolerance_rel=cfg.depth_tolerance_rel,
                             invalid_depth=cfg.invalid_depth, splat_scale=cfg.splat_scale, near=cfg.near)
    timer.add("projections", 1)  # frames projected (the support pass's reused ones count once)
    return depth, proj


def _view_support_filter(run: _Run, st: _GroupState) -> None:
    """The support pass: drop the instances seen with a detection in too few of the frames they project into.

    It projects once to count each instance's views and supported views, then drops the
    unsupported instances. The projection pass then projects again only the frames that a dropped
    instance touched (a splat in the image or a membership pixel: it may hide something there) and
    reuses the others' projections, renumbered (without their label images, which only the rerun
    recording needs).
    """
    if not run.support_pass:
        return
    assert st.inst is not None and run.cfg.min_view_support is not None
    frames = st.group.frames
    if not len(st.inst):
        run.done["support"] += len(frames)
        return
    support = ViewSupport(len(st.inst), run.cfg.support_iou)
    for i in frames:
        _, proj = _project(run, st, i, last=False)
        support.add_frame(proj.ids, proj.boxes, run.raw_boxes[i][0])
        if run.recorder is None:
            st.reuse[i] = dataclasses.replace(proj, labels=None)
        run.tick("support", "view support")
    keep = support.keep(run.cfg.min_view_support)
    st.result.view_support = support.ratio()[keep]
    if keep.all():
        return
    run.dropped += int((~keep).sum())
    gone = np.flatnonzero(~keep)
    row = np.cumsum(keep) - 1  # old instance row -> new row
    for i in list(st.reuse):
        if _dropped_touch(st.reuse[i], gone):
            del st.reuse[i]
        else:
            st.reuse[i] = dataclasses.replace(st.reuse[i], ids=row[st.reuse[i].ids], touched=None)
    st.inst = st.inst.subset(keep)
    st.rs = RenderSet.from_instances(st.inst)


def _label_frames(run: _Run, st: _GroupState) -> None:
    """The projection pass: the group's instances get their ids and every frame its labels."""
    ds, cfg, method, timer, gr = run.ds, run.cfg, run.method, run.timer, st.result
    inst = st.inst
    assert inst is not None
    gr.vmap, gr.instances, gr.disagreement, gr.id_offset = st.vmap, inst, instance_disagreement(inst), run.next_instance
    ids = st.ids = np.arange(len(inst), dtype=np.int64) + run.next_instance
    run.next_instance += len(inst)
    occ = st.occ = occupancy_grid(ds, st.group.frames, cast(float, gr.floor_z)) if cfg.artefacts else None
    depth: np.ndarray | None  # None for a reused projection whose depth is not needed
    for i in st.group.frames:
        proj = st.reuse.pop(i, None)
        if proj is None:
            depth, proj = _project(run, st, i, last=True)
        else:
            depth = st.depth.take(i, last=True)
            if depth is None and occ is not None:
                depth = ds.load_depth(i)
        with timer.time("annotate_s"):
            anns = _map_kind(method).annotate_projection(proj, inst, ids, i + 1, len(run.annotations) + 1)
            if cfg.min_label_score is not None and anns:
                anns = _demote_unsure(anns, cfg.min_label_score, i, run.low_boxes, len(run.annotations) + 1)
        run.add_labels(i, anns)
        if occ is not None:
            assert depth is not None  # loaded above whenever the occupancy map needs it
            occ.integrate(depth, ds.intrinsics(i), ds.records[i].T_world_cam)
        if run.recorder is not None:
            record_frame(run.recorder, ds, i, anns, run.classes, proj)
        run.tick("proj", "pseudo-labels")
    if run.recorder is not None and len(inst):
        run.recorder.log_map(st.group.name, inst.voxel_centres(), inst.classes[inst.voxel_instance()], inst.voxel_size)


def _group_artefacts(run: _Run, st: _GroupState) -> None:
    """The group's voxel map, PLYs, top-down maps and instance table (when ``artefacts``)."""
    gr = st.result
    if not run.cfg.artefacts:
        return
    assert gr.vmap is not None and gr.instances is not None and gr.disagreement is not None and st.ids is not None
    with run.timer.time("artefacts_s"):
        gdir = run.art_dir / safe_name(st.group.name) if len(run.groups) > 1 else run.art_dir
        gr.artefacts = map_artefacts(gdir, run.ds, st.group.name, st.group.frames, gr.vmap, gr.instances,
                                     gr.disagreement, st.ids, run.classes, run.cfg, st.occ, gr.view_support)


def _images(ds: Dataset) -> list[dict]:
    """The COCO ``images`` of every frame (id = frame index + 1)."""
    return [coco_io.make_image(r.index + 1, ds.cameras[r.camera].width, ds.cameras[r.camera].height, r.rgb,
                               frame_id=r.id, frame_index=r.index, episode=r.episode, stamp_ns=r.stamp_ns)
            for r in ds.records]


def _summarise(run: _Run, ignored: list[dict]) -> LabelSummary:
    """The counts of the run (quality and timing come later)."""
    cfg, classes, anns, n_lab, n_raw = run.cfg, run.classes, run.annotations, run.n_lab, run.n_raw
    K = len(classes)
    demoted = [a for a in ignored if "from_instance" in a]
    summary = LabelSummary(method=cfg.method, detections=run.source.name, frames=len(run.ds), episodes=len(run.groups))
    summary.labels = len(anns)
    summary.ignore_regions = len(ignored)
    if cfg.ignore_score_threshold is not None:
        summary.notes.append(f"ignore regions: {len(ignored) - len(demoted)} unlabelled detection(s) scoring {cfg.ignore_score_threshold:g} to "
                             f"{run.threshold:g}, written as crowd annotations (ignore_score_threshold)")
    summary.labels_per_frame = LabelSummary.per_frame_stats(n_lab)
    per_class = np.bincount(np.array([a["category_id"] for a in anns], np.int64), minlength=K + 1)
    summary.labels_per_class = {c: int(per_class[k + 1]) for k, c in enumerate(classes)}
    summary.frames_labelled = int((n_lab > 0).sum())
    summary.frames_with_detections = int((n_raw > 0).sum())
    summary.frames_gained = int(((n_lab > 0) & (n_raw == 0)).sum())
    summary.frames_lost = int(((n_lab == 0) & (n_raw > 0)).sum())
    if not run.method.uses_map:
        return summary
    all_cls = np.concatenate([r.instances.classes for r in run.results if r.instances is not None] or [np.zeros(0, np.int64)])
    all_ent = np.concatenate([r.disagreement for r in run.results if r.disagreement is not None] or [np.zeros(0)])
    cnt = np.bincount(all_cls, minlength=K + 1)
    summary.instances = int(all_cls.size)
    summary.instances_per_class = {c: int(cnt[k + 1]) for k, c in enumerate(classes)}
    summary.mean_disagreement = float(all_ent.mean()) if all_ent.size else None
    summary.reward = {r.name: float(r.reward) for r in run.results}
    if run.support_pass:
        summary.notes.append(f"view support: {run.dropped} instance(s) dropped, seen with a detection in fewer than "
                             f"{cfg.min_view_support:.0%} of the frames they project into (min_view_support)")
    if cfg.min_label_score is not None:
        summary.notes.append(f"label score: {len({a['from_instance'] for a in demoted})} instance(s) with a consistent "
                             f"probability of their class below {cfg.min_label_score:g} written as {len(demoted)} "
                             "ignore region(s) instead of labels (min_label_score)")
    if cfg.merge_codetected:
        summary.notes.append(f"co-detection merge: {run.merged} instance(s) merged into touching ones "
                             f"(merge_codetected = false keeps the paper's same-class components)")
    return summary


def _info(run: _Run) -> dict[str, Any]:
    """The label file's ``info``: tool, method, detection source, resolved config, instance id ranges."""
    cfg, results = run.cfg, run.results
    return {
        "description": f"lookaround pseudo-labels ({cfg.method})",
        "version": __version__, "tool": f"lookaround {__version__}",
        "date_created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "method": cfg.method, "soft_targets": run.method.soft_targets, "detections": run.source.describe(),
        "dataset": str(run.ds.root), "config": cfg.to_dict(),
        "instance_ids": {r.name: [r.id_offset, r.id_offset + (len(r.instances) if r.instances is not None else 0)] for r in results}
        if run.method.uses_map else "one per annotation",
    }


def _quality(run: _Run, gt: GroundTruth, coco: dict) -> dict[str, Any]:
    """Precision/recall at IoU 0.5 of the raw detections (above the threshold) and of the labels."""
    from lookaround_cli.evaluation.label_quality import label_quality

    raw_anns: list[dict[str, Any]] = []
    for i, (b, lab, s) in run.raw_boxes.items():
        for k in range(len(lab)):
            raw_anns.append({"id": len(raw_anns) + 1, "image_id": i + 1, "category_id": int(lab[k]),
                             "bbox": [float(x) for x in b[k]], "score": float(s[k]), "iscrowd": 0, "area": float(b[k][2] * b[k][3])})
    raw_coco = coco_io.make_coco(coco["images"], raw_anns, run.classes)
    q_raw = label_quality(gt.coco, raw_coco, 0.5)
    q_lab = label_quality(gt.coco, coco, 0.5)
    return {"iou": 0.5, "ground_truth": str(gt.path), "raw": q_raw.to_dict(), "labels": q_lab.to_dict()}


def _write_outputs(run: _Run, out: Path, coco: dict, summary: LabelSummary, notes: list[str], t_start: float) -> LabelResult:
    """Sample pictures, the rerun recording's end, timings, then the label file and its summary JSON."""
    timer, art_dir, want_art = run.timer, run.art_dir, run.cfg.artefacts
    samples_written: list[Path] = []
    with timer.time("artefacts_s"):
        if want_art:
            sample_raw, sample_lab = label_samples(run.source, run.annotations, run.n_lab, run.cfg.viz_samples, run.threshold)
            samples_written = sample_pictures(art_dir, run.ds, sample_raw, sample_lab, run.classes, run.cfg.method)
    if run.recorder is not None:
        run.recorder.close()
        notes.append(f"rerun recording: {run.recorder.path}")
    summary.notes = summary.notes + notes
    t0 = time.perf_counter()
    summary.timing = dict(timer.t)
    summary.timing["total_s"] = time.perf_counter() - t_start
    summary.timing["fps"] = len(run.ds) / max(summary.timing["total_s"], 1e-9)
    for key, n in (("map_update_s", run.done["map"]), ("project_s", run.done["proj"])):
        if timer.t.get(key):
            summary.timing[key.replace("_s", "_fps")] = n / timer.t[key]
    coco["info"]["summary"] = summary.to_dict()
    if samples_written:
        coco["info"]["samples"] = [str(p) for p in samples_written]
    coco_io.save_coco(out, coco)
    summary_path = out.with_name(out.stem + ".summary.json")
    summary.timing["write_s"] = time.perf_counter() - t0
    write_json_atomic(summary_path, {"output": str(out), "artefacts": str(art_dir) if want_art else None,
                                     "groups": {r.name: r.artefacts for r in run.results}, **summary.to_dict()})
    return LabelResult(out, coco, summary, run.results, art_dir if want_art else None, summary_path)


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
