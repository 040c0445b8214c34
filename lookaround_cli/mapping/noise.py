"""Synthetic detections for developing and testing the map without a detector.

- :class:`ViewDependentNoise` turns ground-truth instance masks (a per-pixel instance-id image and
  an instance -> class table) into :class:`FrameDetections` whose class distribution depends on
  the viewing direction and distance, so that some views of an object confidently predict a wrong
  class, the way a real detector fails on unusual viewpoints. Seeded and deterministic per view.
  With a :class:`FactorNoiseModel` (fitted to a real detector's premise measurement by
  :func:`lookaround_cli.evaluation.noise_fit.fit_factor_noise`) the chance that a view is detected
  and that its class is right follow how the object is seen instead: distance, angle to its front,
  truncation and occlusion, plus a per-object difficulty.
- :class:`BoxScene` is a tiny ray-cast scene (axis-aligned boxes on a floor) that renders depth and
  instance-id images from posed pinhole cameras.
- :func:`depth_segments` cuts a depth image into surfaces at depth discontinuities, a geometric
  stand-in for instance masks on real recordings.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import json
import math
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike

from lookaround_cli.core.detections import FrameDetections, boxes_from_masks
from lookaround_cli.geometry.camera import Intrinsics


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> np.ndarray:
    """``T_world_cam`` of an OpenCV optical camera at ``eye`` looking at ``target`` (world z up).

    Args:
        eye: (3,) camera centre (m).
        target: (3,) point the optical axis passes through (m).
        up: (3,) world up direction; image rows point away from it.

    Returns:
        (4, 4) camera-to-world transform.
    """
    eye = np.asarray(eye, np.float64)
    z = np.asarray(target, np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, np.float64))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


@dataclass
class BoxScene:
    """Axis-aligned boxes standing in a world with a floor at ``z = floor_z`` (z up).

    Attributes:
        lo: (B, 3) lower corners (m).
        hi: (B, 3) upper corners (m).
        classes: (B,) class of each box in ``1..K``; box ``b`` has instance id ``b + 1``.
        floor_z: floor height (m); the floor gets depth but instance id 0. None: no floor.
    """

    lo: np.ndarray
    hi: np.ndarray
    classes: np.ndarray
    floor_z: float | None = 0.0

    def __post_init__(self) -> None:
        self.lo = np.asarray(self.lo, np.float64).reshape(-1, 3)
        self.hi = np.asarray(self.hi, np.float64).reshape(-1, 3)
        self.classes = np.asarray(self.classes, np.int64).reshape(-1)

    @property
    def instance_classes(self) -> np.ndarray:
        """(B+1,) class of each instance id, index 0 (no object) -> 0."""
        return np.concatenate([[0], self.classes])

    def render(self, intr: Intrinsics, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray-cast depth and instance ids.

        Args:
            intr: pinhole intrinsics (pixel centres at integer coordinates).
            T_world_cam: (4, 4) camera-to-world transform.

        Returns:
            depth: (H, W) float32 z-depth (m), 0 where no surface is hit.
            instance: (H, W) int32 instance id (box index + 1), 0 for floor / nothing.
        """
        u, v = np.meshgrid(np.arange(intr.width, dtype=np.float64), np.arange(intr.height, dtype=np.float64))
        xr, yr = ((u - intr.cx) / intr.fx).reshape(-1), ((v - intr.cy) / intr.fy).reshape(-1)
        R, o = np.asarray(T_world_cam, np.float64)[:3, :3], np.asarray(T_world_cam, np.float64)[:3, 3]
        # World ray directions with camera z = 1, so the ray parameter t is the z-depth.
        d = [R[a, 0] * xr + R[a, 1] * yr + R[a, 2] for a in range(3)]
        best = np.full(xr.shape, np.inf)
        inst = np.zeros(xr.shape, np.int32)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = [1.0 / da for da in d]
            for b in range(self.lo.shape[0]):
                tn = np.zeros_like(xr)  # slab method; entry point must be in front of the camera
                tf = np.full_like(xr, np.inf)
                for a in range(3):
                    t1 = (self.lo[b, a] - o[a]) * inv[a]
                    t2 = (self.hi[b, a] - o[a]) * inv[a]
                    np.maximum(tn, np.fmin(t1, t2), out=tn)
                    np.minimum(tf, np.fmax(t1, t2), out=tf)
                hit = (tf >= tn) & (tn > 0) & (tn < best)
                best[hit] = tn[hit]
                inst[hit] = b + 1
            if self.floor_z is not None:
                tfl = (self.floor_z - o[2]) * inv[2]
                hit = (tfl > 0) & (tfl < best)
                best[hit] = tfl[hit]
                inst[hit] = 0
        depth = np.where(np.isfinite(best), best, 0).astype(np.float32)
        return depth.reshape(intr.height, intr.width), inst.reshape(intr.height, intr.width)


def depth_segments(depth: np.ndarray, rel_jump: float = 0.03, abs_jump: float = 0.02, min_area: int = 500,
                   max_segments: int = 32) -> np.ndarray:
    """Cut a depth image into connected surfaces separated by depth discontinuities.

    A pixel is an edge when the depth to its right or lower neighbour jumps by more than
    ``abs_jump + rel_jump * z``; the 4-connected regions of valid non-edge pixels are the segments.

    Args:
        depth: (H, W) float32 depth (m), 0 or NaN = invalid.
        rel_jump: relative jump threshold.
        abs_jump: absolute jump threshold (m).
        min_area: smallest segment kept (px).
        max_segments: keep at most this many, largest first.

    Returns:
        (H, W) int32 segment ids (1 = largest), 0 = no segment.
    """
    d = np.nan_to_num(np.asarray(depth, np.float32), nan=0.0)
    valid = d > 0
    thr = abs_jump + rel_jump * d
    edge = np.zeros(d.shape, bool)
    jx = np.abs(np.diff(d, axis=1)) > thr[:, :-1]
    jy = np.abs(np.diff(d, axis=0)) > thr[:-1, :]
    edge[:, :-1] |= jx
    edge[:, 1:] |= jx
    edge[:-1, :] |= jy
    edge[1:, :] |= jy
    n, lab, stats, _ = cv2.connectedComponentsWithStats((valid & ~edge).view(np.uint8), connectivity=4)
    area = stats[1:, cv2.CC_STAT_AREA]
    order = np.argsort(-area, kind="stable")
    order = order[area[order] >= min_area][:max_segments]
    remap = np.zeros(n, np.int32)
    remap[order + 1] = np.arange(1, order.size + 1, dtype=np.int32)
    return remap[lab]


def detections_from_instances(instance: np.ndarray, instance_classes: np.ndarray, num_classes: int,
                              confidence: float = 1.0, min_pixels: int = 1) -> tuple[FrameDetections, np.ndarray]:
    """Noise-free detections: one per instance id present, its true class with ``confidence``.

    Args:
        instance: (H, W) int instance ids, 0 = none.
        instance_classes: (I,) class of each instance id (index 0 unused).
        num_classes: K.
        confidence: probability of the true class; the rest goes to background.
        min_pixels: instances with fewer pixels get no detection.

    Returns:
        The detections and the (N,) instance id of each.
    """
    ids = _present_ids(instance, min_pixels)
    probs = np.zeros((ids.size, num_classes + 1), np.float32)
    labels = np.asarray(instance_classes)[ids].astype(np.int64)
    probs[np.arange(ids.size), labels] = confidence
    probs[:, 0] += 1.0 - confidence
    masks = instance[None] == ids[:, None, None]
    return FrameDetections(masks, probs, probs[np.arange(ids.size), labels], labels, boxes_from_masks(masks)), ids


def _present_ids(instance: np.ndarray, min_pixels: int) -> np.ndarray:
    counts = np.bincount(instance.reshape(-1).astype(np.int64))
    ids = np.flatnonzero(counts >= max(min_pixels, 1))
    return ids[ids > 0]


#: the viewing factors a :class:`FactorNoiseModel` may use (names of ``annotations[].view`` keys)
NOISE_FACTORS = ("distance_m", "front_angle_deg", "box_inside", "mask_visible")
FACTOR_NOISE_FORMAT = "lookaround-factor-noise"


def _logit(p: np.ndarray | float) -> np.ndarray:
    q = np.clip(np.asarray(p, np.float64), 1e-4, 1 - 1e-4)
    return np.log(q / (1 - q))


@dataclass
class FactorNoiseModel:
    """Per-view detection and class noise as a function of how an object is seen.

    For a view with factors ``f`` (some may be unknown):
    ``logit P(detected) = logit(base_detect) + sum_f detect_logit[f][bin] + y`` and
    ``logit P(right class | detected) = logit(base_accuracy) + sum_f accuracy_logit[f][bin] + z``,
    where ``y ~ N(0, object_sigma_detect)`` and ``z ~ N(0, object_sigma)`` are drawn once per
    object (some objects are hard to find, or to name, from every side). A wrong view predicts the object's fixed confuser class with probability
    ``confuser_share``, otherwise another class at random. Unknown factors and bins add 0.

    Attributes:
        bins: factor -> bin edges (``[lo, hi)``).
        detect_logit, accuracy_logit: factor -> per-bin logit offsets.
        base_detect, base_accuracy: the probabilities at zero offsets.
        object_sigma: standard deviation of the per-object logit difficulty of the class.
        object_sigma_detect: standard deviation of the per-object logit offset of detection.
        confuser_share: share of wrong views that predict the object's confuser class.
        right_conf, wrong_conf: ranges of the predicted class's probability in right / wrong views.
        source: what the model was fitted to.
    """

    bins: dict[str, tuple[float, ...]]
    detect_logit: dict[str, tuple[float, ...]]
    accuracy_logit: dict[str, tuple[float, ...]]
    base_detect: float
    base_accuracy: float
    object_sigma: float = 0.0
    object_sigma_detect: float = 0.0
    confuser_share: float = 1.0
    right_conf: tuple[float, float] = (0.55, 0.95)
    wrong_conf: tuple[float, float] = (0.5, 0.8)
    source: str = ""

    def _offset(self, table: dict[str, tuple[float, ...]], factors: dict[str, float]) -> float:
        out = 0.0
        for f, offs in table.items():
            x = factors.get(f)
            if x is None or not math.isfinite(float(x)):
                continue
            edges = self.bins[f]
            k = int(np.searchsorted(edges, float(x), side="right")) - 1
            if 0 <= k < len(offs):
                out += float(offs[k])
        return out

    def p_detect(self, factors: dict[str, float], object_offset: float = 0.0) -> float:
        """Probability that a view with these factors is detected (``object_offset``: the object's logit offset)."""
        x = float(_logit(self.base_detect)) + self._offset(self.detect_logit, factors) + object_offset
        return float(1.0 / (1.0 + math.exp(-x)))

    def accuracy_logit_of(self, factors: dict[str, float]) -> float:
        """logit of P(right class | detected) before the object's difficulty."""
        return float(_logit(self.base_accuracy)) + self._offset(self.accuracy_logit, factors)

    def to_dict(self) -> dict:
        return {"format": FACTOR_NOISE_FORMAT, "version": 1, "bins": {k: [None if not math.isfinite(x) else x for x in v] for k, v in self.bins.items()},
                "detect_logit": {k: list(v) for k, v in self.detect_logit.items()},
                "accuracy_logit": {k: list(v) for k, v in self.accuracy_logit.items()},
                "base_detect": self.base_detect, "base_accuracy": self.base_accuracy, "object_sigma": self.object_sigma,
                "object_sigma_detect": self.object_sigma_detect, "confuser_share": self.confuser_share, "right_conf": list(self.right_conf), "wrong_conf": list(self.wrong_conf),
                "source": self.source}

    @staticmethod
    def from_dict(d: dict) -> "FactorNoiseModel":
        if d.get("format") != FACTOR_NOISE_FORMAT:
            raise ValueError(f"not a {FACTOR_NOISE_FORMAT} document (format {d.get('format')!r})")
        return FactorNoiseModel(
            bins={k: tuple(float("inf") if x is None else float(x) for x in v) for k, v in d["bins"].items()},
            detect_logit={k: tuple(float(x) for x in v) for k, v in d["detect_logit"].items()},
            accuracy_logit={k: tuple(float(x) for x in v) for k, v in d["accuracy_logit"].items()},
            base_detect=float(d["base_detect"]), base_accuracy=float(d["base_accuracy"]),
            object_sigma=float(d.get("object_sigma", 0.0)), object_sigma_detect=float(d.get("object_sigma_detect", 0.0)),
            confuser_share=float(d.get("confuser_share", 1.0)),
            right_conf=tuple(d.get("right_conf", (0.55, 0.95))), wrong_conf=tuple(d.get("wrong_conf", (0.5, 0.8))),
            source=str(d.get("source", "")))

    @staticmethod
    def load(path: Path | str) -> "FactorNoiseModel":
        """Read a fitted model (JSON).

        Raises:
            InputError: the file is missing or is not a fitted noise model.
        """
        from lookaround_cli.errors import InputError

        p = Path(path)
        try:
            return FactorNoiseModel.from_dict(json.loads(p.read_text()))
        except FileNotFoundError:
            raise InputError(f"{p}: no such noise model file (fit one with `python -m benchmarks.premise --fit-noise`)") from None
        except (ValueError, KeyError, TypeError) as e:
            raise InputError(f"{p}: not a fitted noise model ({e})") from None


@dataclass
class ViewDependentNoise:
    """Class noise that depends on where an object is seen from.

    Each instance gets, from the seed, a "bad" azimuth sector covering ``wrong_fraction`` of the
    circle (the horizontal direction from the object to the camera, world z up) and a confuser
    class different from its own. Views from inside the sector, or from farther than ``far_m``,
    predict the confuser with probability drawn from ``wrong_conf``; other views predict the true
    class with probability drawn from ``right_conf``. The remaining mass is split at random between
    background and the other classes. Draws are seeded by ``(seed, frame_index, instance id)``, so a
    frame always gets the same detections.

    Attributes:
        num_classes: K.
        wrong_fraction: fraction of the azimuth circle from which views are wrong, in [0, 1].
        wrong_conf: (low, high) range of the confuser's probability in bad views.
        right_conf: (low, high) range of the true class's probability in good views.
        far_m: views from farther than this (m) are bad too; None: distance does not matter.
        random_wrong: probability that any other view is bad too (view-independent noise).
        miss_prob: probability that a visible instance is not detected at all.
        min_pixels: instances with fewer visible pixels are not detected.
        seed: random seed.
        model: a fitted :class:`FactorNoiseModel`; when set, detection and class errors follow the
            view factors passed to :meth:`__call__` (``wrong_fraction``, ``far_m``,
            ``random_wrong``, ``miss_prob`` and the confidence ranges are then unused).
    """

    num_classes: int
    wrong_fraction: float = 0.3
    wrong_conf: tuple[float, float] = (0.5, 0.8)
    right_conf: tuple[float, float] = (0.55, 0.95)
    far_m: float | None = None
    random_wrong: float = 0.0
    miss_prob: float = 0.0
    min_pixels: int = 50
    seed: int = 0
    model: FactorNoiseModel | None = None
    _per_instance: dict[int, tuple[float, int]] = field(default_factory=dict, repr=False, compare=False)

    def object_difficulty(self, instance_id: int) -> tuple[float, float]:
        """A fitted model's per-object logit offsets (detection, class), fixed per seed and object."""
        if self.model is None:
            return 0.0, 0.0
        y, z = np.random.default_rng([self.seed, 104729, int(instance_id)]).standard_normal(2)
        return float(y * self.model.object_sigma_detect), float(z * self.model.object_sigma)

    def instance_traits(self, instance_id: int, true_class: int) -> tuple[float, int]:
        """(bad-sector centre azimuth (rad), confuser class) of an instance."""
        key = int(instance_id)
        if key not in self._per_instance:
            rng = np.random.default_rng([self.seed, 7919, key])
            others = [c for c in range(1, self.num_classes + 1) if c != true_class] or [true_class]
            self._per_instance[key] = (float(rng.uniform(-np.pi, np.pi)), int(rng.choice(others)))
        return self._per_instance[key]

    def is_bad_view(self, instance_id: int, true_class: int, azimuth: float, distance: float) -> bool:
        """Whether a view from ``azimuth`` (rad) and ``distance`` (m) predicts the confuser."""
        centre, _ = self.instance_traits(instance_id, true_class)
        gap = abs((azimuth - centre + np.pi) % (2 * np.pi) - np.pi)
        bad = gap < np.pi * self.wrong_fraction
        return bool(bad or (self.far_m is not None and distance > self.far_m))

    def __call__(self, instance: np.ndarray, instance_classes: np.ndarray, depth: np.ndarray, intr: Intrinsics,
                 T_world_cam: np.ndarray, frame_index: int,
                 factors: dict[int, dict[str, float]] | None = None) -> tuple[FrameDetections, np.ndarray, np.ndarray]:
        """Noisy detections of one frame.

        Args:
            instance: (H, W) int instance ids, 0 = none.
            instance_classes: (I,) true class of each instance id (index 0 unused).
            depth: (H, W) float32 depth (m), used to locate each instance in the world.
            intr: intrinsics.
            T_world_cam: (4, 4) camera-to-world transform.
            frame_index: index of the frame (part of the seed).
            factors: instance id -> its view factors in this frame (``distance_m``,
                ``front_angle_deg``, ``box_inside``, ``mask_visible``), used by a fitted ``model``.

        Returns:
            detections: the N noisy detections.
            instance_ids: (N,) the ground-truth instance of each detection.
            bad: (N,) bool, the detection came from a bad view (its label is the confuser).
        """
        K = self.num_classes
        ids = _present_ids(instance, self.min_pixels)
        cam = np.asarray(T_world_cam, np.float64)[:3, 3]
        rows, labels, keep_ids, bads = [], [], [], []
        flat_inst = instance.reshape(-1)
        flat_d = np.asarray(depth, np.float32).reshape(-1)
        for iid in ids:
            rng = np.random.default_rng([self.seed, int(frame_index), int(iid)])
            miss, random_bad = rng.random(2)
            if self.model is None and miss < self.miss_prob:
                continue
            pix = np.flatnonzero((flat_inst == iid) & (flat_d > 0))
            if pix.size == 0:
                continue
            v, u = np.divmod(pix, intr.width)
            z = flat_d[pix].astype(np.float64)
            pc = np.stack([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z], axis=1)
            centre = np.median(pc @ T_world_cam[:3, :3].T + cam, axis=0)
            rel = cam - centre
            azimuth = float(np.arctan2(rel[1], rel[0]))
            true_c = int(instance_classes[iid])
            _, confuser = self.instance_traits(int(iid), true_c)
            if self.model is not None:
                fv = dict((factors or {}).get(int(iid), {}))
                fv.setdefault("distance_m", float(np.linalg.norm(rel)))
                off_det, off_cls = self.object_difficulty(int(iid))
                if miss > self.model.p_detect(fv, off_det):
                    continue
                p_right = 1.0 / (1.0 + math.exp(-(self.model.accuracy_logit_of(fv) + off_cls)))
                bad = bool(random_bad >= p_right)
                if bad and rng.random() >= self.model.confuser_share:
                    others = [c for c in range(1, K + 1) if c != true_c] or [true_c]
                    label = int(others[int(rng.integers(len(others)))])
                else:
                    label = confuser if bad else true_c
                lo, hi = self.model.wrong_conf if bad else self.model.right_conf
            else:
                bad = self.is_bad_view(int(iid), true_c, azimuth, float(np.linalg.norm(rel))) or random_bad < self.random_wrong
                label = confuser if bad else true_c
                lo, hi = self.wrong_conf if bad else self.right_conf
            p_top = float(rng.uniform(lo, hi))
            rest = rng.dirichlet(np.ones(K))  # over background + the K-1 other classes
            probs = np.zeros(K + 1)
            others = [c for c in range(K + 1) if c != label]
            probs[others] = (1.0 - p_top) * rest
            probs[label] = p_top
            if probs[label] < probs[1:].max():  # keep the label the top object class
                j = 1 + int(np.argmax(probs[1:]))
                probs[label], probs[j] = probs[j], probs[label]
            rows.append(probs)
            labels.append(label)
            keep_ids.append(int(iid))
            bads.append(bad)
        ids_arr = np.asarray(keep_ids, np.int64)
        if not rows:
            return FrameDetections.empty(instance.shape[0], instance.shape[1], K), ids_arr, np.zeros(0, bool)
        probs = np.asarray(rows, np.float32)
        probs /= probs.sum(axis=1, keepdims=True)
        labels_arr = np.asarray(labels, np.int64)
        masks = instance[None] == ids_arr[:, None, None]
        dets = FrameDetections(masks, probs, probs[np.arange(len(rows)), labels_arr], labels_arr, boxes_from_masks(masks))
        return dets, ids_arr, np.asarray(bads, bool)
