"""Sparse semantic voxel map: back-projected detections accumulated per 5 cm voxel.

One implementation serves the offline ``label`` step and the online policy (DESIGN.md).

Per voxel the map keeps the sum of the class-probability vectors of the observations that hit it,
the observation count and the per-class maximum probability (see :class:`MapConfig` for what one
observation is). Voxels are addressed by hashed integer keys: the voxel indices ``(i, j, k)``
(``floor(p / voxel_size)`` of a world point ``p``) packed into one int64, 21 bits per axis, which
covers +-52 km at 5 cm. Keys sort in lexicographic ``(i, j, k)`` order.

Probability sums are stored in fixed point (int64 units of 2**-32). Integer addition is associative,
so the map does not depend on the order in which frames or voxels are added: an incremental build
(:meth:`SemanticVoxelMap.add_frame`), a batch build (:meth:`SemanticVoxelMap.build`) and a merge of
partial maps give bit-identical arrays. The quantisation error (2.3e-10 per observation) is far
below anything a detector's probabilities mean.
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from lookaround_cli.config_override import override
from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.errors import InputError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io.atomic import write_bytes_atomic
from lookaround_cli.mapping.config import ClassRule, MapConfig

KEY_BITS = 21
KEY_OFFSET = 1 << (KEY_BITS - 1)
_KEY_MASK = (1 << KEY_BITS) - 1
#: Fixed-point scale of the stored probability sums.
PROB_SCALE = float(2**32)
MAP_FORMAT = "lookaround-voxel-map"
MAP_FORMAT_VERSION = 1


# --------------------------------------------------------------------------------------- keys


def pack_keys(ijk: np.ndarray) -> np.ndarray:
    """Pack integer voxel indices into int64 keys.

    Args:
        ijk: (M, 3) integer voxel indices, each in ``[-2**20, 2**20)``.

    Returns:
        (M,) int64 keys, monotone in lexicographic ``(i, j, k)`` order.

    Raises:
        ValueError: if an index is out of the representable range.
    """
    ijk = np.asarray(ijk, dtype=np.int64)
    if ijk.size and (ijk.min() < -KEY_OFFSET or ijk.max() >= KEY_OFFSET):
        raise ValueError(f"voxel index out of range +-{KEY_OFFSET}: points too far from the world origin")
    u = ijk + KEY_OFFSET
    return (u[:, 0] << (2 * KEY_BITS)) | (u[:, 1] << KEY_BITS) | u[:, 2]


def unpack_keys(keys: np.ndarray) -> np.ndarray:
    """Inverse of :func:`pack_keys`: (M,) int64 keys -> (M, 3) int64 voxel indices."""
    keys = np.asarray(keys, dtype=np.int64)
    out = np.empty((keys.shape[0], 3), np.int64)
    out[:, 0] = (keys >> (2 * KEY_BITS)) & _KEY_MASK
    out[:, 1] = (keys >> KEY_BITS) & _KEY_MASK
    out[:, 2] = keys & _KEY_MASK
    return out - KEY_OFFSET


def voxel_centres(keys: np.ndarray, voxel_size: float) -> np.ndarray:
    """(M, 3) float64 world centres (m) of the voxels with the given keys."""
    return (unpack_keys(keys) + 0.5) * voxel_size


# -------------------------------------------------------------------------- back-projection


def _check_frame(depth: np.ndarray, intr: Intrinsics, T_world_cam: np.ndarray, dets: FrameDetections) -> None:
    if depth.ndim != 2 or depth.shape != (intr.height, intr.width):
        raise ValueError(f"depth shape {depth.shape} does not match the intrinsics {intr.width}x{intr.height}")
    if len(dets) and dets.image_size != depth.shape:
        raise ValueError(f"mask size {dets.image_size} does not match the depth {depth.shape}")
    T = np.asarray(T_world_cam)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError("T_world_cam must be a finite (4, 4) matrix")


def depth_in_range(depth: np.ndarray, config: MapConfig) -> np.ndarray:
    """(H, W) bool: depth within ``[depth_min, depth_max]`` (NaN and 0 are out)."""
    ok = depth >= config.depth_min
    ok &= depth <= config.depth_max
    return ok


def _median(x: np.ndarray) -> np.float32:
    """Upper median (no interpolation; several times cheaper than ``np.median`` on small arrays)."""
    k = x.size // 2
    return np.float32(np.partition(x, k)[k])


def _mask_crop(mask: np.ndarray, depth: np.ndarray, valid: np.ndarray, kernel: np.ndarray | None,
               config: MapConfig) -> tuple[np.ndarray, int, int] | None:
    """The pixels of one mask kept after erosion, the depth range and outlier rejection.

    Args:
        mask: (H, W) bool.
        depth: (H, W) float32 depth (m).
        valid: (H, W) bool, depth within the configured range.
        kernel: erosion structuring element or None.
        config: map configuration.

    Returns:
        ``(crop, y0, x0)``: a bool image of the kept pixels over the mask's bounding box (plus a
        margin) whose top-left pixel is ``(x0, y0)``; None for an empty mask.
    """
    H, W = mask.shape
    # Everything runs on the mask's bounding box (plus the kernel's reach), so the cost scales
    # with the object, not the image.
    bx, by, bw, bh = cv2.boundingRect(mask.view(np.uint8))
    if bw == 0 or bh == 0:
        return None
    pad = config.erosion_kernel // 2 + 1
    y0, y1 = max(by - pad, 0), min(by + bh + pad, H)
    x0, x1 = max(bx - pad, 0), min(bx + bw + pad, W)
    crop = mask[y0:y1, x0:x1]
    if kernel is not None:
        crop = cv2.erode(crop.view(np.uint8), kernel).view(bool)
    crop = crop & valid[y0:y1, x0:x1]
    if config.outlier_mad_k is not None:
        n = int(np.count_nonzero(crop))
        if n > 2:
            zc = depth[y0:y1, x0:x1]
            # Median and MAD of a regular ~4k-pixel subsample: as good as the full ones, cheaper.
            s = max(1, int(np.sqrt(n / 4096.0)))
            zs = zc[::s, ::s][crop[::s, ::s]]
            if zs.size < 3:
                zs = zc[crop]
            med = _median(zs)
            band = max(config.outlier_mad_k * 1.4826 * float(_median(np.abs(zs - med))), config.outlier_min_band)
            crop &= np.abs(zc - med) <= np.float32(band)
    return crop, int(y0), int(x0)


def mask_points(depth: np.ndarray, intr: Intrinsics, dets: FrameDetections,
                config: MapConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Select the pixels of each detection that go into the map.

    Each mask is eroded (``config.erosion_kernel``), restricted to depths in
    ``[depth_min, depth_max]`` and cleaned of per-mask depth outliers (see :class:`MapConfig`).

    Args:
        depth: (H, W) float32 depth (m), 0 or NaN = invalid.
        intr: the depth image's intrinsics.
        dets: the frame's detections, N of them.
        config: map configuration.

    Returns:
        pixel_index: (P,) int64 flat pixel indices ``v * W + u``.
        det_index: (P,) int64 index of the detection each pixel belongs to (a pixel in two
            overlapping masks appears twice).
        z: (P,) float32 depth (m) of those pixels.
    """
    _check_frame(depth, intr, np.eye(4), dets)
    depth = np.asarray(depth, np.float32)
    W = depth.shape[1]
    pix, det = [], []
    for n, (crop, y0, x0) in _iter_mask_crops(depth, dets, config):
        yy, xx = np.nonzero(crop)
        idx = (yy + y0) * W + (xx + x0)
        pix.append(idx)
        det.append(np.full(idx.size, n, np.int64))
    if not pix:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float32)
    pix_all = np.concatenate(pix).astype(np.int64)
    return pix_all, np.concatenate(det), depth.reshape(-1)[pix_all]


def _iter_mask_crops(depth: np.ndarray, dets: FrameDetections, config: MapConfig,
                     valid: np.ndarray | None = None):
    """Yield ``(n, (crop, y0, x0))`` (see :func:`_mask_crop`) for each detection with enough points."""
    if valid is None:
        valid = depth_in_range(depth, config)
    kernel = None
    if config.erosion_kernel > 1:
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (config.erosion_kernel, config.erosion_kernel))
    for n in range(len(dets)):
        c = _mask_crop(dets.masks[n], depth, valid, kernel, config)
        if c is not None and np.count_nonzero(c[0]) >= max(config.min_mask_points, 1):
            yield n, c


def world_points(pixel_index: np.ndarray, z: np.ndarray, intr: Intrinsics, T_world_cam: np.ndarray) -> np.ndarray:
    """Back-project pixels with depth into the world frame.

    Args:
        pixel_index: (P,) flat pixel indices ``v * W + u``.
        z: (P,) depth (m).
        intr: intrinsics.
        T_world_cam: (4, 4) camera-to-world transform.

    Returns:
        (P, 3) float64 world points (m).
    """
    v, u = np.divmod(np.asarray(pixel_index, np.int64), intr.width)
    z64 = np.asarray(z, np.float64)
    cam = np.stack([(u - intr.cx) / intr.fx * z64, (v - intr.cy) / intr.fy * z64, z64], axis=1)
    T = np.asarray(T_world_cam, dtype=np.float64)
    return cam @ T[:3, :3].T + T[:3, 3]


def _frame_grid(depth_max: float, intr: Intrinsics, T_world_cam: np.ndarray,
                voxel_size: float) -> tuple[np.ndarray, np.ndarray]:
    """Base voxel index (3,) and dims (3,) of a box that contains every point of the frame."""
    T = np.asarray(T_world_cam, dtype=np.float64)
    rx = max(abs(intr.cx), abs(intr.width - 1 - intr.cx)) / intr.fx
    ry = max(abs(intr.cy), abs(intr.height - 1 - intr.cy)) / intr.fy
    reach = depth_max * np.sqrt(1.0 + rx * rx + ry * ry) / voxel_size
    c = T[:3, 3] / voxel_size
    base = np.floor(c - reach).astype(np.int64) - 1
    dims = np.ceil(c + reach).astype(np.int64) + 2 - base
    if np.any(base < -KEY_OFFSET) or np.any(base + dims >= KEY_OFFSET):
        raise ValueError(f"voxel index out of range +-{KEY_OFFSET}: points too far from the world origin")
    return base, dims


def outer_sum(row: np.ndarray, col: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out[v, u] = col[v] + row[u]`` in float32, written in place.

    The same values as ``np.add(row[None, :], col[:, None], out=out)`` (addition commutes
    exactly), about twice as fast: a broadcast copy of the column, then a row add.

    Args:
        row: (W,) float32.
        col: (H,) float32.
        out: (H, W) float32, overwritten.

    Returns:
        ``out``.
    """
    np.copyto(out, col[:, None])
    out += row[None, :]
    return out


def voxel_index_image(depth: np.ndarray, intr: Intrinsics, T_world_cam: np.ndarray, voxel_size: float,
                      base: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """Frame-local linear voxel index of every pixel's back-projected point.

    The ray of pixel ``(u, v)`` rotated into the world is separable
    (``R[:, 0] * rx[u] + R[:, 1] * ry[v] + R[:, 2]``), so each world coordinate costs one outer
    sum and one multiply-add per pixel. Coordinates are taken relative to the frame's box, so the
    float32 resolution (about 3e-5 voxel, under 2 um at 5 cm) does not degrade far from the origin.

    Args:
        depth: (H, W) float32 depth (m); invalid pixels must be 0 (they land in the camera's voxel).
        intr: intrinsics.
        T_world_cam: (4, 4) camera-to-world transform.
        voxel_size: voxel edge (m).
        base, dims: (3,) the frame's box from :func:`_frame_grid` (every point lies inside).

    Returns:
        (H*W,) linear index ``((i - b0) * d1 + (j - b1)) * d2 + (k - b2)``, int32 when the box has
        fewer than 2**31 cells, else int64.
    """
    T = np.asarray(T_world_cam, dtype=np.float64)
    R = T[:3, :3] / voxel_size
    off = T[:3, 3] / voxel_size - base
    rx = (np.arange(intr.width) - intr.cx) / intr.fx
    ry = (np.arange(intr.height) - intr.cy) / intr.fy
    itype = np.int32 if float(np.prod(dims.astype(np.float64))) < 2.0**31 else np.int64
    lin: np.ndarray | None = None
    w = np.empty(depth.shape, np.float32)
    for a in range(3):
        outer_sum((R[a, 0] * rx).astype(np.float32), (R[a, 1] * ry + R[a, 2]).astype(np.float32), w)
        w *= depth
        w += np.float32(off[a])
        # Inside the box every coordinate is >= 1, so truncation is the floor.
        ia = w.astype(itype).reshape(-1)
        if lin is None:
            lin = ia
        else:
            lin *= itype(dims[a])
            lin += ia
    assert lin is not None  # three axes
    return lin


# ------------------------------------------------------------------------- frame observation


@dataclass
class VoxelObservation:
    """Per-voxel contributions of one frame (or any set of observations), keys sorted unique.

    Attributes:
        keys: (V,) int64 sorted unique voxel keys.
        prob_fixed: (V, K+1) int64 probability sums in units of 2**-32.
        count: (V,) int64 observation counts.
        prob_max: (V, K+1) float32 per-class maximum probability.
    """

    keys: np.ndarray
    prob_fixed: np.ndarray
    count: np.ndarray
    prob_max: np.ndarray

    @staticmethod
    def empty(num_channels: int) -> "VoxelObservation":
        return VoxelObservation(np.zeros(0, np.int64), np.zeros((0, num_channels), np.int64),
                                np.zeros(0, np.int64), np.zeros((0, num_channels), np.float32))

    def __len__(self) -> int:
        return int(self.keys.shape[0])


def quantise_probs(probs: np.ndarray) -> np.ndarray:
    """(N, C) probabilities -> (N, C) int64 fixed point (units of 2**-32)."""
    return np.rint(np.asarray(probs, dtype=np.float64) * PROB_SCALE).astype(np.int64)


def observe_frame(depth: np.ndarray, intr: Intrinsics, T_world_cam: np.ndarray, dets: FrameDetections,
                  config: MapConfig) -> VoxelObservation:
    """Voxelise one frame's detections (no map state involved).

    Args:
        depth: (H, W) float32 depth (m), 0 or NaN = invalid.
        intr: intrinsics of the depth (and mask) image.
        T_world_cam: (4, 4) camera-to-world transform.
        dets: the frame's detections, class_probs of K+1 columns.
        config: map configuration.

    Returns:
        The frame's per-voxel contributions.
    """
    _check_frame(depth, intr, T_world_cam, dets)
    C = dets.class_probs.shape[1]
    if len(dets) == 0:
        return VoxelObservation.empty(C)
    depth = np.asarray(depth, np.float32)
    valid = depth_in_range(depth, config)
    clean = np.where(valid, depth, np.float32(0))
    base, dims = _frame_grid(config.depth_max, intr, T_world_cam, config.voxel_size)
    lin_img = voxel_index_image(clean, intr, T_world_cam, config.voxel_size, base, dims).reshape(depth.shape)
    pair_keys, pair_det, pair_n = [], [], []
    for n, (crop, y0, x0) in _iter_mask_crops(clean, dets, config, valid):
        k, cnt = np.unique(lin_img[y0:y0 + crop.shape[0], x0:x0 + crop.shape[1]][crop], return_counts=True)
        pair_keys.append(k)
        pair_n.append(cnt)
        pair_det.append(np.full(k.size, n, np.intp))
    if not pair_keys:
        return VoxelObservation.empty(C)
    lin = np.concatenate(pair_keys).astype(np.int64)
    keys = pack_keys(np.stack(np.unravel_index(lin, tuple(int(x) for x in dims)), axis=1) + base)
    det = np.concatenate(pair_det)
    w = np.concatenate(pair_n).astype(np.int64) if config.weighting == "point" else np.ones(keys.size, np.int64)
    order = np.argsort(keys, kind="stable")
    keys, det, w = keys[order], det[order], w[order]
    first = np.ones(keys.size, bool)
    first[1:] = keys[1:] != keys[:-1]
    starts = np.flatnonzero(first)
    q = quantise_probs(dets.class_probs)
    prob_fixed = np.add.reduceat(q[det] * w[:, None], starts, axis=0)
    count = np.add.reduceat(w, starts)
    prob_max = np.maximum.reduceat(dets.class_probs[det], starts, axis=0)
    return VoxelObservation(keys[starts], prob_fixed, count, prob_max)


def reduce_observations(observations: Iterable[VoxelObservation], num_channels: int) -> VoxelObservation:
    """Combine observations into one (sums and counts added, maxima taken per key)."""
    obs = [o for o in observations if len(o)]
    if not obs:
        return VoxelObservation.empty(num_channels)
    if len(obs) == 1:
        return obs[0]
    keys = np.concatenate([o.keys for o in obs])
    order = np.argsort(keys, kind="stable")
    ks = keys[order]
    first = np.ones(ks.size, bool)
    first[1:] = ks[1:] != ks[:-1]
    starts = np.flatnonzero(first)
    return VoxelObservation(
        ks[starts],
        np.add.reduceat(np.concatenate([o.prob_fixed for o in obs])[order], starts, axis=0),
        np.add.reduceat(np.concatenate([o.count for o in obs])[order], starts),
        np.maximum.reduceat(np.concatenate([o.prob_max for o in obs])[order], starts, axis=0),
    )


# ------------------------------------------------------------------------------- key index


class _KeyIndex:
    """Sorted key -> row index with a small sorted pending part (cheap inserts, log-time lookups).

    New keys go into the pending part; it is folded into the main part when it grows past an
    eighth of it, so the amortised insert cost stays low even for multi-million-voxel maps.
    """

    def __init__(self) -> None:
        self.keys = np.zeros(0, np.int64)
        self.rows = np.zeros(0, np.int64)
        self.pkeys = np.zeros(0, np.int64)
        self.prows = np.zeros(0, np.int64)

    @staticmethod
    def _find(sorted_keys: np.ndarray, sorted_rows: np.ndarray, keys: np.ndarray) -> np.ndarray:
        if sorted_keys.size == 0:
            return np.full(keys.size, -1, np.int64)
        pos = np.searchsorted(sorted_keys, keys)
        pos = np.minimum(pos, sorted_keys.size - 1)
        return np.where(sorted_keys[pos] == keys, sorted_rows[pos], -1)

    def lookup(self, keys: np.ndarray) -> np.ndarray:
        rows = self._find(self.keys, self.rows, keys)
        if self.pkeys.size:
            miss = rows < 0
            rows[miss] = self._find(self.pkeys, self.prows, keys[miss])
        return rows

    @staticmethod
    def _merge(k1: np.ndarray, r1: np.ndarray, k2: np.ndarray, r2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        keys = np.concatenate([k1, k2])
        order = np.argsort(keys, kind="stable")
        return keys[order], np.concatenate([r1, r2])[order]

    def insert(self, keys: np.ndarray, rows: np.ndarray) -> None:
        """Add keys that are not yet present."""
        self.pkeys, self.prows = self._merge(self.pkeys, self.prows, keys, rows)
        if self.pkeys.size > max(4096, self.keys.size // 8):
            self.compact()

    def compact(self) -> None:
        if self.pkeys.size:
            self.keys, self.rows = self._merge(self.keys, self.rows, self.pkeys, self.prows)
            self.pkeys = self.prows = np.zeros(0, np.int64)


# ------------------------------------------------------------------------------------ map


@dataclass
class VoxelArrays:
    """A snapshot of the map, voxels in key order.

    Attributes:
        keys: (M,) int64 sorted voxel keys.
        ijk: (M, 3) int64 voxel indices.
        centres: (M, 3) float64 voxel centres (m, world).
        prob_fixed: (M, K+1) int64 probability sums (units of 2**-32), exact.
        prob_sum: (M, K+1) float64 probability sums.
        counts: (M,) int64 observation counts.
        prob_max: (M, K+1) float32 per-class maxima.
        prob_mean: (M, K+1) float64 mean probability vectors (``prob_sum / counts``).
        voxel_size: voxel edge (m).
    """

    keys: np.ndarray
    ijk: np.ndarray
    centres: np.ndarray
    prob_fixed: np.ndarray
    prob_sum: np.ndarray
    counts: np.ndarray
    prob_max: np.ndarray
    prob_mean: np.ndarray
    voxel_size: float

    def __len__(self) -> int:
        return int(self.keys.shape[0])


def classify_voxels(prob_max: np.ndarray, prob_fixed: np.ndarray, rule: ClassRule,
                    include_background: bool = False) -> np.ndarray:
    """Voxel classes by the paper's max rule or the mean rule.

    Args:
        prob_max: (M, K+1) per-class maximum probabilities.
        prob_fixed: (M, K+1) probability sums (any positive scale; the mean rule only compares them).
        rule: ``"max"``: argmax of the per-class maximum (the class with the highest score among
            the predictions that hit the voxel); ``"mean"``: argmax of the mean vector.
        include_background: whether class 0 may win; if not, the best object class wins and a
            voxel is 0 only when no object class has any probability.

    Returns:
        (M,) int64 classes in ``0..K``; ties go to the lower index.
    """
    if rule == "max":
        s = prob_max
    elif rule == "mean":
        s = prob_fixed
    else:
        raise ValueError(f"class rule must be 'max' or 'mean', got {rule!r}")
    if include_background:
        return np.argmax(s, axis=1).astype(np.int64)
    fg = s[:, 1:]
    cls = np.argmax(fg, axis=1).astype(np.int64) + 1
    if cls.size:
        cls[fg.max(axis=1) <= 0] = 0
    return cls


class SemanticVoxelMap:
    """Sparse semantic voxel map (hashed int64 keys, fixed-point probability sums).

    Args:
        num_classes: K, the number of object classes (probability vectors have K+1 entries).
        config: map configuration (defaults: the paper's).

    Example:
        >>> vmap = SemanticVoxelMap(6)
        >>> vmap.add_frame(depth, intr, T_world_cam, detections)  # doctest: +SKIP
        >>> vox = vmap.voxels()  # doctest: +SKIP
    """

    def __init__(self, num_classes: int, config: MapConfig | None = None) -> None:
        if num_classes < 1:
            raise ValueError(f"num_classes must be >= 1, got {num_classes}")
        self.num_classes = int(num_classes)
        self.config = config or MapConfig()
        C = self.num_channels
        self._n = 0
        self._keys = np.zeros(0, np.int64)
        self._fixed = np.zeros((0, C), np.int64)
        self._count = np.zeros(0, np.int64)
        self._max = np.zeros((0, C), np.float32)
        self._index = _KeyIndex()
        self._snapshot: VoxelArrays | None = None
        self.frames_added = 0

    @property
    def num_channels(self) -> int:
        """K+1, the length of a class-probability vector."""
        return self.num_classes + 1

    def __len__(self) -> int:
        return self._n

    # --------------------------------------------------------------------------- updates

    def _reserve(self, extra: int) -> None:
        need = self._n + extra
        cap = self._keys.shape[0]
        if need <= cap:
            return
        new_cap = max(need, int(cap * 1.5) + 1024)
        C = self.num_channels
        for name, shape, dtype in (("_keys", (new_cap,), np.int64), ("_fixed", (new_cap, C), np.int64),
                                   ("_count", (new_cap,), np.int64), ("_max", (new_cap, C), np.float32)):
            old = getattr(self, name)
            arr = np.zeros(shape, dtype)
            arr[: self._n] = old[: self._n]
            setattr(self, name, arr)

    def add_observation(self, obs: VoxelObservation) -> int:
        """Accumulate per-voxel contributions (from :func:`observe_frame` or another map).

        Returns:
            The number of voxels that were new.
        """
        if obs.prob_fixed.shape[1] != self.num_channels:
            raise ValueError(f"observation has {obs.prob_fixed.shape[1]} classes, map has {self.num_channels}")
        if len(obs) == 0:
            return 0
        self._snapshot = None
        rows = self._index.lookup(obs.keys)
        old = rows >= 0
        r = rows[old]
        self._fixed[r] += obs.prob_fixed[old]
        self._count[r] += obs.count[old]
        self._max[r] = np.maximum(self._max[r], obs.prob_max[old])
        new = ~old
        m = int(new.sum())
        if m:
            self._reserve(m)
            s = slice(self._n, self._n + m)
            self._keys[s] = obs.keys[new]
            self._fixed[s] = obs.prob_fixed[new]
            self._count[s] = obs.count[new]
            self._max[s] = obs.prob_max[new]
            self._index.insert(obs.keys[new], np.arange(self._n, self._n + m, dtype=np.int64))
            self._n += m
        return m

    def add_frame(self, depth: np.ndarray, intrinsics: Intrinsics, T_world_cam: np.ndarray,
                  detections: FrameDetections) -> int:
        """Add one frame's detections.

        Args:
            depth: (H, W) float32 depth (m), 0 or NaN = invalid, registered to the masks.
            intrinsics: the depth image's intrinsics.
            T_world_cam: (4, 4) camera-to-world transform.
            detections: the frame's detections with K+1-column class_probs.

        Returns:
            The number of voxels that were new.
        """
        self._check_dets(detections)
        obs = observe_frame(depth, intrinsics, T_world_cam, detections, self.config)
        self.frames_added += 1
        return self.add_observation(obs)

    def merge(self, other: "SemanticVoxelMap") -> None:
        """Accumulate another map (same class count and voxel size) into this one."""
        if other.voxel_size != self.voxel_size:
            raise ValueError(f"voxel sizes differ: {other.voxel_size} vs {self.voxel_size}")
        v = other.voxels()
        self.add_observation(VoxelObservation(v.keys, v.prob_fixed, v.counts, v.prob_max))
        self.frames_added += other.frames_added

    def _check_dets(self, dets: FrameDetections) -> None:
        if dets.class_probs.shape[1] != self.num_channels:
            raise ValueError(f"detections have {dets.class_probs.shape[1]} class columns, the map expects "
                             f"{self.num_channels} (K={self.num_classes} plus background)")

    @classmethod
    def build(cls, frames: Iterable[tuple[np.ndarray, Intrinsics, np.ndarray, FrameDetections]],
              num_classes: int, config: MapConfig | None = None) -> "SemanticVoxelMap":
        """Batch build from ``(depth, intrinsics, T_world_cam, detections)`` tuples.

        Bit-identical to adding the same frames one by one with :meth:`add_frame` (in any order).
        """
        vmap = cls(num_classes, config)
        obs = []
        for depth, intr, T, dets in frames:
            vmap._check_dets(dets)
            obs.append(observe_frame(depth, intr, T, dets, vmap.config))
            vmap.frames_added += 1
        vmap.add_observation(reduce_observations(obs, vmap.num_channels))
        return vmap

    # ---------------------------------------------------------------------------- queries

    @property
    def voxel_size(self) -> float:
        return self.config.voxel_size

    def voxels(self) -> VoxelArrays:
        """The map's arrays in key order (cached until the next update; do not modify)."""
        if self._snapshot is None:
            self._index.compact()
            rows = self._index.rows
            keys = self._keys[rows]
            fixed = self._fixed[rows]
            counts = self._count[rows]
            prob_sum = fixed / PROB_SCALE
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = prob_sum / np.maximum(counts, 1)[:, None]
            self._snapshot = VoxelArrays(
                keys=keys, ijk=unpack_keys(keys), centres=voxel_centres(keys, self.voxel_size), prob_fixed=fixed,
                prob_sum=prob_sum, counts=counts, prob_max=self._max[rows], prob_mean=mean,
                voxel_size=self.voxel_size,
            )
        return self._snapshot

    def voxel_classes(self, rule: ClassRule | None = None) -> np.ndarray:
        """(M,) int64 voxel classes in key order (``rule`` defaults to ``config.class_rule``)."""
        v = self.voxels()
        return classify_voxels(v.prob_max, v.prob_fixed, rule or self.config.class_rule,
                               self.config.rule_includes_background)

    def lookup(self, keys: np.ndarray) -> np.ndarray:
        """Positions in :meth:`voxels` order of the given keys (-1 where absent)."""
        v = self.voxels()
        keys = np.asarray(keys, np.int64)
        if len(v) == 0:
            return np.full(keys.shape, -1, np.int64)
        pos = np.minimum(np.searchsorted(v.keys, keys), len(v) - 1)
        return np.where(v.keys[pos] == keys, pos, -1)

    def export(self, rule: ClassRule | None = None) -> dict[str, np.ndarray]:
        """Plain arrays for viewers and files: ``centres`` (M, 3) m, ``classes`` (M,),
        ``prob_mean`` (M, K+1), ``counts`` (M,), ``keys`` (M,)."""
        v = self.voxels()
        return {"keys": v.keys, "centres": v.centres, "classes": self.voxel_classes(rule),
                "prob_mean": v.prob_mean, "counts": v.counts}

    # -------------------------------------------------------------------------------- files

    def save(self, path: Path | str) -> None:
        """Write the map as a compressed ``.npz`` (atomically)."""
        v = self.voxels()
        meta = {"format": MAP_FORMAT, "version": MAP_FORMAT_VERSION, "num_classes": self.num_classes,
                "frames_added": self.frames_added, "config": self.config.to_dict()}
        buf = io.BytesIO()
        np.savez_compressed(buf, keys=v.keys, prob_fixed=v.prob_fixed, counts=v.counts, prob_max=v.prob_max,
                            meta=np.frombuffer(json.dumps(meta).encode(), np.uint8))
        write_bytes_atomic(path, buf.getvalue())

    @classmethod
    def load(cls, path: Path | str) -> "SemanticVoxelMap":
        """Read a map written by :meth:`save`.

        Raises:
            InputError: if the file is not a voxel map of a supported version.
        """
        try:
            with np.load(path) as z:
                meta = json.loads(z["meta"].tobytes().decode())
                if meta.get("format") != MAP_FORMAT or int(meta.get("version", 0)) > MAP_FORMAT_VERSION:
                    raise InputError(f"{path}: not a lookaround voxel map of a supported version")
                vmap = cls(int(meta["num_classes"]), override(MapConfig(), meta["config"], str(path)))
                vmap.add_observation(VoxelObservation(z["keys"], z["prob_fixed"], z["counts"], z["prob_max"]))
                vmap.frames_added = int(meta.get("frames_added", 0))
        except (OSError, KeyError, ValueError) as e:
            raise InputError(f"{path}: cannot read voxel map ({e})") from None
        return vmap
