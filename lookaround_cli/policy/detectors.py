"""Detections while exploring, and the per-view cache that makes revisited views free.

Two online detectors implement :class:`OnlineDetector`:

* :class:`GtNoisyDetections` (``--detector gt-noisy``): the simulator's ground-truth instance
  masks of the task classes with :class:`~lookaround_cli.mapping.noise.ViewDependentNoise` class
  probabilities: each object is misclassified (as a fixed confuser class) from a sector of
  viewing directions and from far away. A stand-in for a detector that needs no inference.
* :class:`CheckpointDetections` (``--detector PATH``): a detector checkpoint run by
  :class:`~lookaround_cli.detection.inference.Detector` on the colour image.

:class:`ViewCache` keeps what a view contributed to the voxel map (a
:class:`~lookaround_cli.mapping.voxel_map.VoxelObservation`) per ``(scene, quantised camera
pose)``: when the robot comes back to a view it has seen (within ``cache_xy_m`` and
``cache_yaw_deg``), neither the detector nor the back-projection runs again; the stored voxels
are added once more, as a new observation from that view would add them.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from pathlib import Path
from typing import Protocol

import numpy as np

from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.errors import InputError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.mapping.noise import ViewDependentNoise
from lookaround_cli.mapping.voxel_map import VoxelObservation
from lookaround_cli.policy.config import DetectorConfig
from lookaround_cli.policy.interface import SensorFrame

GT_NOISY = "gt-noisy"


class OnlineDetector(Protocol):
    """A detector run on each view the robot sees while exploring.

    Not a recorded dataset's detections, read by frame index: those are a
    :class:`lookaround_cli.detection.sources.DetectionSource`.
    """

    name: str

    def detect(self, frame: SensorFrame, view_id: int) -> FrameDetections:
        """Detections of ``frame``; ``view_id`` identifies the view (seeds stand-in noise)."""
        ...


def view_key(scene_key: str, T_world_cam: np.ndarray, xy_m: float, yaw_deg: float) -> tuple[str, int, int, int, int]:
    """Cache key of a camera pose: scene, quantised x, y, z (m) and heading of the optical axis.

    Args:
        scene_key: the scene's name.
        T_world_cam: (4, 4) camera-to-world pose.
        xy_m: position quantum (m).
        yaw_deg: heading quantum (degrees).

    Returns:
        ``(scene_key, ix, iy, iz, iyaw)``.
    """
    T = np.asarray(T_world_cam, np.float64)
    fwd = T[:3, 2]
    yaw = math.atan2(fwd[1], fwd[0])
    q = float(xy_m)
    n_yaw = max(int(round(360.0 / yaw_deg)), 1)
    iyaw = int(round(math.degrees(yaw) / (360.0 / n_yaw))) % n_yaw
    return (scene_key, int(round(T[0, 3] / q)), int(round(T[1, 3] / q)), int(round(T[2, 3] / q)), iyaw)


def view_id_of(key: tuple) -> int:
    """A stable 31-bit integer of a view key (seeds the stand-in detector's noise)."""
    import zlib

    return zlib.crc32(repr(key).encode()) & 0x7FFFFFFF


class ViewCache:
    """Least-recently-used store of per-view voxel observations.

    Args:
        max_views: capacity (views).

    Attributes:
        hits, misses: lookup counts since creation.
    """

    def __init__(self, max_views: int = 10000) -> None:
        self.max_views = int(max_views)
        self._store: OrderedDict[tuple, VoxelObservation] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._store)

    def __contains__(self, key: object) -> bool:
        """Whether ``key`` is stored (not counted as a lookup, not moved in the LRU order)."""
        return key in self._store

    def get(self, key: tuple) -> VoxelObservation | None:
        obs = self._store.get(key)
        if obs is None:
            self.misses += 1
            return None
        self._store.move_to_end(key)
        self.hits += 1
        return obs

    def put(self, key: tuple, obs: VoxelObservation) -> None:
        self._store[key] = obs
        self._store.move_to_end(key)
        while len(self._store) > self.max_views:
            self._store.popitem(last=False)

    @property
    def hit_rate(self) -> float:
        n = self.hits + self.misses
        return self.hits / n if n else 0.0


class GtNoisyDetections:
    """Stand-in detector: true instance masks of the task classes, view-dependent noisy classes.

    Args:
        instance_classes: (I,) task class of every scene instance id (0 = not a task object).
        num_classes: K.
        config: noise settings.
        intrinsics: the camera's intrinsics (frames' size; locates objects for the view direction).

    Raises:
        InputError: at detection time, if a frame carries no simulator ground truth.
    """

    name = GT_NOISY

    def __init__(self, instance_classes: np.ndarray, num_classes: int, config: DetectorConfig,
                 intrinsics: Intrinsics, scene=None) -> None:
        self.lut = np.asarray(instance_classes, np.int64)
        self.intrinsics = intrinsics
        w, h = intrinsics.width, intrinsics.height
        min_px = max(1, int(round(config.min_pixels_at_640 * w * h / (640 * 480))))
        model = None
        self.probe = None
        if config.noise_model:
            from lookaround_cli.mapping.noise import FactorNoiseModel

            model = FactorNoiseModel.load(config.noise_model)
            if scene is None:
                raise InputError("detector noise_model needs the simulator scene (the views' factors are computed from it)")
            from lookaround_cli.sim.view_factors import ViewFactorProbe

            self.probe = ViewFactorProbe(scene, threads=1)
        self.noise = ViewDependentNoise(num_classes, wrong_fraction=config.wrong_fraction, far_m=config.far_m,
                                        random_wrong=config.random_wrong, miss_prob=config.miss_prob,
                                        min_pixels=min_px, seed=config.noise_seed, model=model)

    def detect(self, frame: SensorFrame, view_id: int) -> FrameDetections:
        gt = frame.ground_truth
        inst = getattr(gt, "instance", None)
        if inst is None:
            raise InputError("explore.detector.spec gt-noisy needs simulator ground truth; use a detector checkpoint for real data")
        inst = np.asarray(inst)
        ok = (inst > 0) & (inst < self.lut.size)
        task = np.where(ok, inst, 0)
        task = np.where(self.lut[task] > 0, task, 0)
        factors = None
        if self.probe is not None:
            clean = getattr(gt, "depth_clean", None)
            factors = self.probe.factors(task, clean if clean is not None else frame.depth, frame.T_world_cam, self.intrinsics)
        dets, _, _ = self.noise(task, self.lut, frame.depth, self.intrinsics, frame.T_world_cam, view_id, factors)
        return dets


class CheckpointDetections:
    """A detector checkpoint run on each frame's colour image.

    Args:
        weights: checkpoint path.
        task_classes: the task classes (default: the checkpoint's / the paper's six).
        score_thresh: detection score threshold (None: the checkpoint's).
        threads: torch CPU threads (None: torch's default).
        min_score: the caller drops detections scoring less (the explorer's
            ``map_score_threshold``); see :func:`raise_score_floor`.
    """

    def __init__(self, weights: str | Path, task_classes: tuple[str, ...] | None = None,
                 score_thresh: float | None = None, threads: int | None = 1, min_score: float = 0.0) -> None:
        from lookaround_cli.detection.config import InferenceConfig
        from lookaround_cli.detection.inference import Detector

        p = Path(weights)
        if not p.is_file():
            raise InputError(f"explore.detector.spec {weights}: no such checkpoint (or use gt-noisy in the simulator)")
        self.detector = Detector.from_weights(p, task_classes, config=InferenceConfig(batch_size=1, score_thresh=score_thresh,
                                                                                     threads=threads, device="cpu"))
        self.name = p.stem
        raise_score_floor(self.detector, min_score)

    @classmethod
    def from_detector(cls, detector, name: str = "detector", min_score: float = 0.0) -> "CheckpointDetections":
        """Wrap an already loaded :class:`~lookaround_cli.detection.inference.Detector` (``min_score``:
        see :func:`raise_score_floor`)."""
        obj = cls.__new__(cls)
        obj.detector = detector
        obj.name = name
        raise_score_floor(detector, min_score)
        return obj

    def detect(self, frame: SensorFrame, view_id: int) -> FrameDetections:
        if frame.rgb is None:
            raise InputError("a checkpoint detector needs colour images; the backend renders depth only")
        return self.detector([frame.rgb])[0]

    def detect_many(self, frames: list[SensorFrame]) -> list[FrameDetections]:
        """:meth:`detect` of several frames in one forward pass (the explorer batches a macro-step's views).

        On the compact detector the detections are array for array those of one frame at a time
        (``tests/test_policy_detectors.py``) at about 2/3 of the CPU time per frame.
        """
        images = [f.rgb for f in frames if f.rgb is not None]
        if len(images) < len(frames):
            raise InputError("a checkpoint detector needs colour images; the backend renders depth only")
        return self.detector(images) if images else []


def raise_score_floor(detector, min_score: float) -> bool:
    """Let the detector skip what its caller drops: detections scoring below ``min_score``.

    With a detector whose labels are the task classes (identity class map), a detection's task
    score is its model score, so raising the model's box score threshold to ``min_score`` keeps
    exactly the detections scoring ``>= min_score``: NMS keeps a box only against higher-scoring
    boxes, which the threshold keeps too, and at most ``detections_per_img`` of them are kept
    either way. The mask head and mask pasting then run on those few detections only (about 18
    per 128x96 frame scoring >= 0.05, under 1 scoring >= 0.5 with the compact detector:
    1.5x faster detection, identical detections, benchmarks/results/explore.md).

    Args:
        detector: a :class:`~lookaround_cli.detection.inference.Detector`.
        min_score: the caller's score threshold (0: nothing changes).

    Returns:
        Whether the threshold was raised (not for a mapped class space, where task scores are
        sums of model scores, nor when the detector's own threshold is higher).
    """
    heads = detector.model.roi_heads
    # scores > floor  <=>  scores >= min_score, for float32 scores
    floor = float(np.nextafter(np.float32(min_score), np.float32(0)))
    if min_score <= 0 or not detector.info.class_map.is_identity or floor <= float(heads.score_thresh):
        return False
    heads.score_thresh = floor
    return True


def make_online_detector(config: DetectorConfig, instance_classes: np.ndarray | None, num_classes: int,
                         intrinsics: Intrinsics, task_classes: tuple[str, ...] | None = None, scene=None,
                         min_score: float = 0.0) -> OnlineDetector:
    """The online detector a :class:`DetectorConfig` names (``scene``: the simulator scene, for a fitted noise model;
    ``min_score``: the caller drops detections scoring less, see :func:`raise_score_floor`).

    Raises:
        InputError: ``gt-noisy`` without a scene's instance classes, or a missing checkpoint.
    """
    if config.spec == GT_NOISY:
        if instance_classes is None:
            raise InputError("explore.detector.spec gt-noisy works only in the simulator (it needs ground-truth instances)")
        return GtNoisyDetections(instance_classes, num_classes, config, intrinsics, scene)
    return CheckpointDetections(config.spec, task_classes, config.score_thresh, min_score=min_score)
