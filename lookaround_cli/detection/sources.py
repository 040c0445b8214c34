"""Detection sources: the detections of a recorded dataset, read by frame index.

``label``, the label-free consistency score and the premise measurement read them through a
:class:`DetectionSource`, which never runs a detector (the explorer's detector on the views it
renders is a :class:`lookaround_cli.policy.detectors.OnlineDetector`). The names (``--detections``):

- ``NAME``: the detection cache ``DATASET/detections/NAME/`` written by ``lookaround detect``.
- ``gt``: the ground-truth masks of ``annotations/ground_truth.json`` as confident detections
  (one per annotated object, its true class with probability ``gt_confidence``, the rest on
  background): the map and the labels from them are what a perfect detector would give.
- ``gt-noisy[:SEED]``: the same masks with view-dependent class noise
  (:class:`lookaround_cli.mapping.noise.ViewDependentNoise`, seeded; default seed 0): from some
  directions each object is confidently predicted as another class, as a real detector fails on
  unusual viewpoints. Objects are identified across frames by the annotations' ``instance_id``
  (or ``track_id``); without one, every annotation counts as its own object, which makes the
  noise view-independent.

Ground-truth frames are matched to dataset frames by ``images[].file_name`` (the frame's colour
image path relative to the dataset root) or, failing that, by ``images[].frame_id``; categories
are matched to the task classes by name (case and ``_``/``-`` insensitive, with the detector's
class aliases, e.g. ``sofa`` -> ``couch``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from lookaround_cli.core.detections import FrameDetections, boxes_from_masks
from lookaround_cli.errors import InputError
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.dataset import Dataset

GT_NAMES = ("gt", "gt-noisy")


class DetectionSource(Protocol):
    """Detections of a recorded dataset, by frame index: a detection cache, or ground truth (noisy or not).

    Attributes:
        name: the ``--detections`` value.
        class_names: task classes of the detections, label order 1..K.
    """

    name: str
    class_names: tuple[str, ...]

    def get(self, index: int, depth: np.ndarray | None = None) -> FrameDetections:
        """Detections of dataset frame ``index`` (``depth``: its (H, W) depth, m, if loaded)."""
        ...

    def describe(self) -> dict[str, Any]:
        """JSON-serialisable description (recorded in the output)."""
        ...


def _normalise(name: str) -> str:
    return " ".join(str(name).replace("_", " ").replace("-", " ").lower().split())


def _category_to_task(categories: list[dict], classes: tuple[str, ...]) -> dict[int, int]:
    """COCO category id -> task label 1..K (categories that are no task class are left out)."""
    from lookaround_cli.detection.class_map import synonyms

    names: dict[str, int] = {}
    for k, c in enumerate(classes):
        names[_normalise(c)] = k + 1
    for k, c in enumerate(classes):
        for alias in synonyms(c):
            names.setdefault(alias, k + 1)
    return {int(c["id"]): names[_normalise(c["name"])] for c in categories if _normalise(c["name"]) in names}


@dataclass
class GroundTruthFrame:
    """The ground truth of one frame.

    Attributes:
        segmentations: N COCO segmentations (RLE dicts or polygon lists).
        labels: (N,) int64 task labels 1..K.
        instance_ids: (N,) int64 object ids (``instance_id``/``track_id``, else the annotation id).
        boxes: (N, 4) float64 COCO boxes ``x, y, w, h`` (px).
        areas: (N,) float64 mask areas (px).
        views: N dicts, each annotation's ``view`` (its viewing conditions, as the simulator
            records them: :mod:`lookaround_cli.sim.view_factors`), ``{}`` where it has none.
    """

    segmentations: list[Any]
    labels: np.ndarray
    instance_ids: np.ndarray
    boxes: np.ndarray
    areas: np.ndarray
    views: list[dict] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def masks(self, height: int, width: int) -> np.ndarray:
        """(N, H, W) bool masks."""
        if not self.segmentations:
            return np.zeros((0, height, width), bool)
        if all(isinstance(s, dict) for s in self.segmentations):
            return coco_io.rles_to_masks(self.segmentations, height, width)
        return np.stack([coco_io.segmentation_to_mask(s, height, width) for s in self.segmentations])


@dataclass
class GroundTruth:
    """Ground truth of a dataset, aligned with its frames.

    Attributes:
        path: the COCO file.
        coco: the COCO document as read.
        classes: task classes (label order 1..K).
        frames: one entry per dataset frame, None where the frame is not in the ground truth.
        has_instance_ids: whether annotations carry object ids.
        notes: remarks (categories left out, frames not found).
    """

    path: Path
    coco: dict
    classes: tuple[str, ...]
    frames: list[GroundTruthFrame | None]
    has_instance_ids: bool
    notes: list[str] = field(default_factory=list)

    @staticmethod
    def load(dataset: Dataset, classes: tuple[str, ...], path: Path | None = None) -> "GroundTruth | None":
        """Read ``annotations/ground_truth.json`` (or ``path``); None when it does not exist.

        Raises:
            InputError: unreadable file, no frame or no category matched.
        """
        path = Path(path) if path is not None else dataset.annotation_path("ground_truth")
        if not path.is_file():
            return None
        coco = coco_io.load_coco(path)
        cat_map = _category_to_task(coco["categories"], classes)
        if not cat_map:
            raise InputError(f"{path}: none of its categories ({', '.join(c['name'] for c in coco['categories'])}) "
                             f"is a task class ({', '.join(classes)})")
        notes = []
        left = sorted(c["name"] for c in coco["categories"] if int(c["id"]) not in cat_map)
        if left:
            notes.append(f"ground-truth categories that are no task class are ignored: {', '.join(left)}")
        by_file = {r.rgb: r.index for r in dataset.records}
        by_id = {r.id: r.index for r in dataset.records}
        img_frame: dict[int, int] = {}
        missing = 0
        for im in coco["images"]:
            idx = by_file.get(str(im.get("file_name", "")))
            if idx is None and "frame_id" in im:
                idx = by_id.get(str(im["frame_id"]))
            if idx is None:
                missing += 1
                continue
            img_frame[int(im["id"])] = idx
        if not img_frame:
            raise InputError(f"{path}: no image matches a dataset frame (images[].file_name must be the frame's "
                             f"colour path relative to the dataset root, e.g. {dataset.records[0].rgb if len(dataset) else 'rgb/000000.jpg'})")
        if missing:
            notes.append(f"{missing} ground-truth image(s) are not dataset frames and are ignored")
        per: dict[int, list[dict]] = {i: [] for i in img_frame.values()}
        has_ids = True
        for a in coco["annotations"]:
            if a.get("iscrowd", 0) or int(a["image_id"]) not in img_frame:
                continue
            lab = cat_map.get(int(a["category_id"]))
            if lab is None:
                continue
            if "instance_id" not in a and "track_id" not in a:
                has_ids = False
            per[img_frame[int(a["image_id"])]].append(dict(a, _label=lab))
        frames: list[GroundTruthFrame | None] = [None] * len(dataset)
        for idx, anns in per.items():
            frames[idx] = GroundTruthFrame(
                segmentations=[a.get("segmentation") for a in anns],
                labels=np.array([a["_label"] for a in anns], np.int64),
                instance_ids=np.array([int(a.get("instance_id", a.get("track_id", a["id"]))) for a in anns], np.int64),
                boxes=np.array([a.get("bbox", [0, 0, 0, 0]) for a in anns], np.float64).reshape(-1, 4),
                areas=np.array([float(a.get("area", 0.0)) for a in anns], np.float64),
                views=[a["view"] if isinstance(a.get("view"), dict) else {} for a in anns],
            )
        return GroundTruth(path, coco, tuple(classes), frames, has_ids, notes)


class GroundTruthSource:
    """``--detections gt``: ground-truth masks as confident detections.

    Args:
        gt: the ground truth.
        confidence: probability of the true class (the rest on background).
    """

    def __init__(self, gt: GroundTruth, dataset: Dataset, confidence: float = 1.0) -> None:
        self.gt = gt
        self.dataset = dataset
        self.confidence = float(confidence)
        self.name = "gt"
        self.class_names = gt.classes

    def _masks(self, index: int) -> tuple[np.ndarray, GroundTruthFrame | None]:
        intr = self.dataset.intrinsics(index)
        g = self.gt.frames[index]
        if g is None or len(g) == 0:
            return np.zeros((0, intr.height, intr.width), bool), g
        return g.masks(intr.height, intr.width), g

    def get(self, index: int, depth: np.ndarray | None = None) -> FrameDetections:
        masks, g = self._masks(index)
        K = len(self.class_names)
        if g is None or len(g) == 0:
            return FrameDetections.empty(masks.shape[1], masks.shape[2], K)
        keep = masks.reshape(masks.shape[0], -1).any(axis=1)
        masks, labels = masks[keep], g.labels[keep]
        probs = np.zeros((labels.size, K + 1), np.float32)
        probs[np.arange(labels.size), labels] = self.confidence
        probs[:, 0] += 1.0 - self.confidence
        return FrameDetections(masks, probs, probs[np.arange(labels.size), labels], labels, boxes_from_masks(masks))

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "kind": "ground truth", "path": str(self.gt.path), "confidence": self.confidence}


class NoisyGroundTruthSource(GroundTruthSource):
    """``--detections gt-noisy[:SEED]``: ground-truth masks with view-dependent class noise.

    Args:
        gt: the ground truth.
        dataset: the dataset (poses and intrinsics).
        seed: noise seed.
        noise: further :class:`ViewDependentNoise` keyword arguments.
    """

    def __init__(self, gt: GroundTruth, dataset: Dataset, seed: int = 0, noise: dict[str, Any] | None = None) -> None:
        super().__init__(gt, dataset, 1.0)
        from lookaround_cli.mapping.noise import ViewDependentNoise

        self.name = f"gt-noisy:{seed}"
        kwargs = dict(noise or {})
        kwargs.pop("seed", None)
        kwargs.pop("num_classes", None)
        if isinstance(kwargs.get("model"), (str, Path)):  # [noise] model = "fitted.json": view-factor noise
            from lookaround_cli.mapping.noise import FactorNoiseModel

            kwargs["model"] = FactorNoiseModel.load(kwargs["model"])
        try:
            self.noise = ViewDependentNoise(num_classes=len(gt.classes), seed=int(seed), **kwargs)
        except TypeError as e:
            raise InputError(f"label config [noise]: {e}") from None
        # Compact object ids 1..M over the whole dataset, so that an object keeps its traits.
        ids = [g.instance_ids for g in gt.frames if g is not None and len(g)]
        all_ids = np.unique(np.concatenate(ids)) if ids else np.zeros(0, np.int64)
        self._ids = all_ids
        self._classes = np.zeros(all_ids.size + 1, np.int64)
        for g in gt.frames:
            if g is not None and len(g):
                self._classes[np.searchsorted(all_ids, g.instance_ids) + 1] = g.labels

    def get(self, index: int, depth: np.ndarray | None = None) -> FrameDetections:
        masks, g = self._masks(index)
        K = len(self.class_names)
        H, W = masks.shape[1], masks.shape[2]
        if g is None or len(g) == 0:
            return FrameDetections.empty(H, W, K)
        if depth is None:
            depth = self.dataset.load_depth(index)
        compact = np.searchsorted(self._ids, g.instance_ids) + 1
        inst = np.zeros((H, W), np.int32)
        area = masks.reshape(masks.shape[0], -1).sum(axis=1)
        for n in np.argsort(-area, kind="stable"):  # larger first, smaller objects on top
            inst[masks[n]] = compact[n]
        # the viewing conditions the recorder stored per annotation (a fitted noise model uses them)
        factors = {int(compact[n]): g.views[n] for n in range(len(g)) if n < len(g.views) and g.views[n]}
        dets, _, _ = self.noise(inst, self._classes, depth, self.dataset.intrinsics(index),
                                self.dataset.records[index].T_world_cam, index, factors)
        return dets

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d.update(kind="ground truth with view-dependent class noise", seed=self.noise.seed,
                 noise={k: (v.source or "fitted") if k == "model" and v is not None else v
                        for k, v in vars(self.noise).items() if not k.startswith("_")},
                 objects_identified_by="instance_id" if self.gt.has_instance_ids else "annotation id (view-independent noise)")
        return d


class CacheSource:
    """``--detections NAME``: the detection cache of ``lookaround detect``."""

    def __init__(self, dataset: Dataset, name: str) -> None:
        from lookaround_cli.detection.cache import DetectionCache

        self.cache = DetectionCache.open(dataset, name)
        if len(self.cache) != len(dataset):
            raise InputError(f"{self.cache.root}: {len(self.cache)} frames of detections for a dataset of {len(dataset)}; "
                             f"rerun `lookaround detect ... --overwrite`")
        self.name = name
        self.class_names = tuple(self.cache.class_names)

    def get(self, index: int, depth: np.ndarray | None = None) -> FrameDetections:
        return self.cache[index]

    def describe(self) -> dict[str, Any]:
        meta = self.cache.meta
        return {"name": self.name, "kind": "detection cache", "path": str(self.cache.root), "key": meta.get("key"),
                "detector": meta.get("detector")}


def parse_source_name(name: str) -> tuple[str, int | None]:
    """``"gt-noisy:3"`` -> ``("gt-noisy", 3)``; ``"gt"`` -> ``("gt", None)``; others unchanged.

    Raises:
        InputError: a malformed seed.
    """
    base, _, arg = name.partition(":")
    if base in GT_NAMES:
        if base == "gt" and arg:
            raise InputError(f"`source` {name}: 'gt' takes no seed (did you mean gt-noisy:{arg}?)")
        if not arg:
            return base, (0 if base == "gt-noisy" else None)
        try:
            return base, int(arg)
        except ValueError:
            raise InputError(f"`source` {name}: the seed after ':' must be an integer") from None
    return name, None


def open_source(dataset: Dataset, name: str, classes: tuple[str, ...] | None, gt_confidence: float = 1.0,
                noise: dict[str, Any] | None = None, gt: GroundTruth | None = None) -> DetectionSource:
    """Open a detection source by its ``--detections`` name.

    Args:
        dataset: the dataset.
        name: ``gt``, ``gt-noisy[:SEED]`` or a detection cache name.
        classes: task classes (None: the detections' own, or the paper's for ground truth).
        gt_confidence: probability of the true class for ``gt``.
        noise: ViewDependentNoise options for ``gt-noisy``.
        gt: already loaded ground truth (for the ``gt`` sources).

    Raises:
        InputError: unknown name, missing ground truth, class lists that differ.
    """
    base, seed = parse_source_name(name)
    if base in GT_NAMES:
        from lookaround_cli.classes import DEFAULT_TASK_CLASSES

        task = tuple(classes) if classes else DEFAULT_TASK_CLASSES
        if gt is None or tuple(gt.classes) != task:
            gt = GroundTruth.load(dataset, task)
        if gt is None:
            raise InputError(f"`source` {name} needs {dataset.annotation_path('ground_truth')}, which does not exist")
        if base == "gt":
            return GroundTruthSource(gt, dataset, gt_confidence)
        return NoisyGroundTruthSource(gt, dataset, int(seed or 0), noise)
    src = CacheSource(dataset, name)
    if classes and [_normalise(c) for c in classes] != [_normalise(c) for c in src.class_names]:
        raise InputError(f"detections {name!r} have classes ({', '.join(src.class_names)}) but the label config asks for "
                         f"({', '.join(classes)}); drop 'classes' from the config or rerun detect with that class list")
    return src
