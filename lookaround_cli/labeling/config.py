"""Configuration of the pseudo-labelling step (``lookaround label``).

Every default is the paper's (or DESIGN.md's) value where one exists; the others are our choices
and say so. The voxel map's own parameters live in :class:`lookaround_cli.mapping.config.MapConfig`
(nested here as ``map``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.errors import InputError
from lookaround_cli.labeling.methods.registry import DEFAULT_METHOD, get_method, method_names
from lookaround_cli.mapping.config import MapConfig

if TYPE_CHECKING:
    from lookaround_cli.labeling.methods.base import LabelMethod

#: A labelling method's name (:func:`lookaround_cli.labeling.methods.registry.method_names`).
Method = str
#: The bundled methods' names (methods registered later are in ``method_names()``).
METHODS: tuple[str, ...] = method_names()
#: Image area the ``min_area`` default refers to (640x480 px).
REFERENCE_PIXELS = 640 * 480


@dataclass(frozen=True)
class LabelConfig:
    """Parameters of projection, filtering and output of the pseudo-labels.

    Attributes:
        method: the labelling method's name (:mod:`lookaround_cli.labeling.methods.registry`):
            ``"reconciliation"`` (ours: 3D-consistent labels with soft targets, the
            instances' consistent probabilities), ``"seal"`` (SEAL's perception module: the same
            3D-consistent masks, boxes, classes and instance ids, but ``class_probs`` one-hot on
            the voxel class, i.e. no soft targets) or ``"self-training"`` (the detector's own
            detections above ``self_training_threshold``, no map; ``class_probs`` one-hot on the
            detected class and one fresh ``instance_id`` per detection, so neither soft targets
            nor cross-view positives exist), or a method added to the registry.
        classes: task class names, label order 1..K (index 0 = background). None (default): the
            detections' own classes (the paper's six for ``gt`` sources).
        map: voxel map, instance and top-down map parameters.
        map_per: ``"episode"`` (default: one map per episode, each episode its own world frame)
            or ``"dataset"`` (one map over all frames: episodes share a world frame).
        map_score_threshold: detections with a lower score are not put into the map. Our choice
            0.5, the same detections as the self-training baseline keeps: a torchvision detector
            outputs everything above 0.05 (``box_score_thresh``), mostly noise, and every
            detection in the map makes object voxels. 0 puts every cached detection in.
        self_training_threshold: score threshold of the self-training baseline (our choice 0.5).
        depth_tolerance: absolute part (m) of the occlusion test: a pixel keeps the label of the
            nearest rendered instance voxel only when the frame's depth ``d`` and the voxel
            centre's depth ``z`` satisfy ``|d - z| <= depth_tolerance + depth_tolerance_rel * z``.
            ``d`` much smaller: something is in front (occluded); much larger: the ray passed
            through the voxel's place (a splat overhanging a silhouette). Our choice: 0.10 m,
            twice the voxel size (a voxel centre lies up to 0.043 m behind the surface it holds).
        depth_tolerance_rel: relative part (our choice 0.02, depth noise of RGB-D sensors).
        invalid_depth: pixels without depth (0) are ``"drop"``-ped from the labels (default: no
            evidence of visibility) or ``"keep"``-ed (e.g. black screens that the sensor misses).
        splat_scale: each voxel is rendered as a square of side
            ``splat_scale * f * voxel_size / z`` px (rounded up to an odd size; z-buffered),
            the projected footprint of the voxel; 1.0 leaves no holes between neighbouring
            voxels of a surface.
        near: voxels nearer than this to the camera (m) are not rendered.
        min_area: pseudo-labels with fewer pixels are dropped; given at 640x480 and scaled with
            the image area (DESIGN.md: about 100 px at 640x480, so 25 px at 320x240).
        merge_codetected: merge touching instances that the same detections cover (one object
            that view-dependent class mistakes split into pieces of different classes; see
            :mod:`lookaround_cli.labeling.consolidate`). Our addition, off by default (the paper's
            instances: same-class components); on, it raised label precision from 0.53 to 0.90 under
            view-dependent class noise on the synthetic box scenes.
        merge_rule: class of a merged instance: ``"mean"`` (argmax of its consistent
            probabilities over object classes, default) or ``"max"`` (the paper's highest-score rule).
        merge_min_ratio: touching instances merge when the detections covering both are at least
            this fraction of the detections covering the less-covered one (and at least 2).
        floor_clearance: voxels less than this height (m) above the floor are not object voxels
            (None: keep them). The floor height is the dataset's ``floor_z`` metadata when present,
            else estimated for each map from the frames' depth (the 10th percentile over frames of each frame's 2nd-percentile point height; the world
            frame is z up, DESIGN.md). Our addition, not the paper's: masks that bleed onto the floor
            and detections of floor patterns otherwise become floor-sized instances, and they join
            every object standing on the floor into one component.
        min_view_support: instances whose view support is lower are dropped (None: keep all). The
            support is the fraction of the frames an instance is projected into in which a map
            detection of any class overlaps its projected box with IoU >= ``support_iou`` (see
            :mod:`lookaround_cli.labeling.support`). Our addition, not the paper's: it keeps the
            objects the detector agrees on across views and drops one-off mistakes and mask bleed,
            which the projection would otherwise copy into every view.
        support_iou: box IoU at which a detection supports a projection (our choice: 0.3).
        min_label_score: map instances whose consistent probability of their own class is lower
            are written as ignore regions (crowd boxes, as ``ignore_score_threshold``'s) in every
            frame they project into, instead of as labels (None, the default: every instance is a
            label, as in the paper). Our addition, a filter on the map's own confidence: the labels
            of instances the views did not agree on train as neither object nor background.
        ignore_score_threshold: detections scoring from this up to the method's own threshold
            (``map_score_threshold`` or ``self_training_threshold``), and not overlapping a label
            of their frame (box IoU >= 0.5), are written as ignore regions: COCO crowd
            annotations (``iscrowd: 1``, box polygon) that fine-tuning trains neither as object
            nor as background (:mod:`lookaround_cli.detection.ignore`). Our addition, not the
            paper's (our choice: 0.1; None writes none): the labels of a frame miss most of the
            objects the detector is unsure of, and without ignore regions every such object
            trains as background, so the classes the detector is least sure of are unlearnt.
        gt_confidence: probability of the true class of ``--detections gt`` detections (the
            rest goes to background; 1.0 = one-hot).
        noise: keyword arguments of :class:`lookaround_cli.mapping.noise.ViewDependentNoise` for
            ``--detections gt-noisy[:SEED]`` (its defaults where absent; ``seed`` comes from the
            source name).
        depth_cache_mb: decoded depth images kept in memory between the map pass and the
            projection pass (MiB; frames beyond it are decoded again). 0 disables the cache.
        viz_samples: number of frames (evenly spaced) that get a side-by-side PNG.
        artefacts: write the PLY, PNG and voxel-map artefacts.
    """

    method: Method = DEFAULT_METHOD
    classes: tuple[str, ...] | None = None
    map: MapConfig = field(default_factory=MapConfig)
    map_per: Literal["episode", "dataset"] = "episode"
    map_score_threshold: float = 0.5
    self_training_threshold: float = 0.5
    depth_tolerance: float = 0.10
    depth_tolerance_rel: float = 0.02
    invalid_depth: Literal["drop", "keep"] = "drop"
    splat_scale: float = 1.0
    near: float = 0.05
    min_area: float = 100.0
    merge_codetected: bool = False
    merge_rule: Literal["mean", "max"] = "mean"
    merge_min_ratio: float = 0.5
    floor_clearance: float | None = 0.10
    min_view_support: float | None = 0.3
    support_iou: float = 0.3
    min_label_score: float | None = None
    ignore_score_threshold: float | None = 0.1
    gt_confidence: float = 1.0
    noise: dict[str, Any] = field(default_factory=dict)
    depth_cache_mb: int = 512
    viz_samples: int = 6
    artefacts: bool = True

    def __post_init__(self) -> None:
        get_method(self.method)  # raises InputError naming the known methods
        if self.classes is not None and not self.classes:
            raise InputError("classes: need at least one task class")
        if self.map_per not in ("episode", "dataset"):
            raise InputError(f"map_per must be 'episode' or 'dataset', got {self.map_per!r}")
        if self.invalid_depth not in ("drop", "keep"):
            raise InputError(f"invalid_depth must be 'drop' or 'keep', got {self.invalid_depth!r}")
        for name in ("depth_tolerance", "depth_tolerance_rel", "min_area", "near", "map_score_threshold"):
            if getattr(self, name) < 0:
                raise InputError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.floor_clearance is not None and self.floor_clearance < 0:
            raise InputError(f"floor_clearance must be >= 0 m or None, got {self.floor_clearance}")
        if self.min_view_support is not None and not 0 <= self.min_view_support <= 1:
            raise InputError(f"min_view_support must be in [0, 1] or None, got {self.min_view_support}")
        if self.ignore_score_threshold is not None and not 0 <= self.ignore_score_threshold <= 1:
            raise InputError(f"ignore_score_threshold must be in [0, 1] or None, got {self.ignore_score_threshold}")
        if self.min_label_score is not None and not 0 <= self.min_label_score <= 1:
            raise InputError(f"min_label_score must be in [0, 1] or None, got {self.min_label_score}")
        if not 0 < self.support_iou <= 1:
            raise InputError(f"support_iou must be in (0, 1], got {self.support_iou}")
        if self.merge_rule not in ("mean", "max"):
            raise InputError(f"merge_rule must be 'mean' or 'max', got {self.merge_rule!r}")
        if not 0 < self.merge_min_ratio <= 1:
            raise InputError(f"merge_min_ratio must be in (0, 1], got {self.merge_min_ratio}")
        if not self.splat_scale > 0:
            raise InputError(f"splat_scale must be > 0, got {self.splat_scale}")
        if not 0 < self.gt_confidence <= 1:
            raise InputError(f"gt_confidence must be in (0, 1], got {self.gt_confidence}")
        if not 0 <= self.self_training_threshold <= 1:
            raise InputError(f"self_training_threshold must be in [0, 1], got {self.self_training_threshold}")
        if not 0 <= self.depth_tolerance_rel < 1:
            raise InputError(f"depth_tolerance_rel must be in [0, 1), got {self.depth_tolerance_rel}")
        if self.depth_cache_mb < 0:
            raise InputError(f"depth_cache_mb must be >= 0, got {self.depth_cache_mb}")
        if self.viz_samples < 0:
            raise InputError(f"viz_samples must be >= 0, got {self.viz_samples}")

    @property
    def num_classes(self) -> int:
        """K, the number of task classes (the paper's six while ``classes`` is unresolved)."""
        return len(self.classes or DEFAULT_TASK_CLASSES)

    @property
    def label_method(self) -> LabelMethod:
        """The method object of :attr:`method` (from the registry)."""
        return get_method(self.method)

    @property
    def uses_map(self) -> bool:
        """Whether the method builds the voxel map (all bundled ones but self-training)."""
        return self.label_method.uses_map

    @property
    def soft_targets(self) -> bool:
        """Whether ``class_probs`` carry soft targets (reconciliation only, of the bundled ones)."""
        return self.label_method.soft_targets

    def min_area_px(self, height: int, width: int) -> float:
        """The area threshold (px) for an image of ``height`` x ``width``."""
        return self.min_area * (height * width) / REFERENCE_PIXELS

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict of all fields (``map`` nested)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["map"] = self.map.to_dict()
        d["classes"] = None if self.classes is None else list(self.classes)
        d["noise"] = dict(self.noise)
        return d


def load_label_config(path: Any, base: LabelConfig | None = None) -> LabelConfig:
    """Read a TOML or JSON config file into a :class:`LabelConfig`.

    The file may hold ``[label]`` and ``[map]`` tables (or ``label.map``), or the label options at
    the top level with an optional ``[map]`` table.

    Args:
        path: the file (None: ``base`` unchanged).
        base: the config to update (default: the defaults).

    Raises:
        InputError: unreadable file, unknown keys, invalid values.
    """
    from lookaround_cli.config_file import load_config_file
    from lookaround_cli.config_override import override

    base = base or LabelConfig()
    if path is None:
        return base
    data = load_config_file(path)
    values: dict[str, Any] = {}
    if isinstance(data.get("label"), dict):
        values.update(data["label"])
        extra = sorted(k for k in data if k not in ("label", "map"))
        if extra:
            raise InputError(f"{path}: unknown top-level table(s) {', '.join(extra)} (expected [label] and [map])")
    else:
        values.update(data)
    if isinstance(data.get("map"), dict):
        values["map"] = {**values.get("map", {}), **data["map"]}
    return override(base, values, str(path))
