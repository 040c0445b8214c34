"""Projection of the map's 3D instances into a frame, with an occlusion test against its depth.

Per frame, vectorised (no per-voxel or per-pixel Python loop):

1. Culling: instances whose bounding box lies outside the camera's view are skipped; the voxel
   centres of the others are moved into the camera frame and projected. A voxel is splatted only
   when it is visible at its own centre pixel: the frame's depth there agrees with the voxel's
   depth (see 4), or is missing.
2. Splats: each voxel is a square of side ``s = splat_scale * f * voxel_size / z`` px, its
   projected footprint, centred on its projected centre (rounded to a pixel); an odd side
   ``2h + 1 >= s`` with ``h = ceil((s - 1) / 2)`` leaves no hole between neighbouring voxels.
3. Z-buffer: each voxel writes the key ``round(z / 0.1 mm) * 2**20 + instance`` (exact in float64)
   at its centre pixel; a min-filter (``cv2.erode``) with a ``(2h+1)``-square kernel gives every
   pixel the nearest voxel whose splat covers it. Half-widths are rounded up to levels (at most
   1/8 larger); all levels share one canvas (a cascade of small min-filters, see
   :func:`_splat_cascade`), and splats of half-width 8 px or more are filtered on a coarser grid.
4. Occlusion test against the frame's depth ``d``, for each covered pixel:

   - membership: the pixel's back-projected point falls in a voxel of an instance (or within
     ``membership_dilation`` voxels of one, the instance's own voxels first): that instance is
     what the pixel sees. This is exact at occlusion boundaries and on surfaces seen at grazing
     angles, where a splat's single depth cannot stand for the surface it covers;
   - otherwise depth agreement: the nearest splat's instance is kept when
     ``|d - z| <= depth_tolerance + depth_tolerance_rel * z`` (z the voxel centre's depth),
     which fills small holes in the voxel surface. A nearer ``d`` means something hides the
     instance there (mapped or not); a farther ``d`` means the splat overhangs a silhouette;
   - pixels without depth keep the nearest splat's instance or nothing (``invalid_depth``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.mapping.instances import Instances
from lookaround_cli.labeling.rle import encode_label_image
from lookaround_cli.mapping.voxel_map import outer_sum, pack_keys, unpack_keys

#: Depth quantum of the z-buffer keys (m).
Z_QUANTUM = 1e-4
#: Instance ids per key (the low 20 bits of the key).
ID_BITS = 20
_ID_SCALE = float(2**ID_BITS)
_ID_MASK = 2**ID_BITS - 1
#: Key of an empty pixel: larger than any splat's (z up to 429 km), instance bits all set.
EMPTY_KEY = float(2**52 + _ID_MASK)


def _level_of(h: np.ndarray) -> np.ndarray:
    """Round half-widths up to a level: exact up to 15, then up to a multiple of
    ``2**(floor(log2 h) - 3)`` (eight levels per octave, at most 1/8 larger).
    """
    h = np.asarray(h, np.int64)
    out = h.copy()
    big = h >= 16
    if big.any():
        e = np.floor(np.log2(h[big])).astype(np.int64) - 3
        q = np.left_shift(1, e)
        out[big] = -(-h[big] // q) * q
    return out


#: 26-neighbourhood offsets (without the centre), nearest first (faces, edges, corners).
_NEIGHBOURS = sorted(((a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)),
                     key=lambda o: (abs(o[0]) + abs(o[1]) + abs(o[2]), o))


class VoxelLookup:
    """Voxel index -> instance, with the instances' voxels dilated by a few voxels.

    A voxel of an instance maps to that instance; other voxels within ``dilation`` steps (26-
    neighbourhood) map to the instance that reaches them first (face neighbours before edge
    before corner neighbours, then the lower instance id). A dense grid over the instances'
    bounding box answers queries when it has at most ``max_dense_cells`` cells, else a sorted key
    array (``searchsorted``).

    Args:
        keys: (V,) int64 voxel keys of the instances' voxels.
        instance: (V,) int64 instance of each.
        dilation: steps of dilation (0: exact membership only).
        max_dense_cells: dense grid limit.
    """

    def __init__(self, keys: np.ndarray, instance: np.ndarray, dilation: int = 1, max_dense_cells: int = 32 * 2**20) -> None:
        ijk = unpack_keys(keys)
        inst = np.asarray(instance, np.int64)
        layers_ijk, layers_inst = [ijk], [inst]
        front_ijk, front_inst = ijk, inst
        for _ in range(max(int(dilation), 0)):
            nb = np.concatenate([front_ijk + np.asarray(o) for o in _NEIGHBOURS])
            ni = np.tile(front_inst, len(_NEIGHBOURS))
            layers_ijk.append(nb)
            layers_inst.append(ni)
            front_ijk, front_inst = nb, ni
        all_ijk = np.concatenate(layers_ijk) if ijk.size else np.zeros((0, 3), np.int64)
        all_inst = np.concatenate(layers_inst) if ijk.size else np.zeros(0, np.int64)
        # First claim wins: the instance's own voxels, then the dilation layers in order.
        k = pack_keys(all_ijk)
        uk, first = np.unique(k, return_index=True)
        self.keys = uk
        self.inst = all_inst[first]
        self.dense: np.ndarray | None = None
        self._flat = np.full(1, -1, np.int32)
        self._flat8: np.ndarray | None = None
        self.lo = np.zeros(3, np.int64)
        if uk.size:
            u_ijk = unpack_keys(uk)
            self.lo = u_ijk.min(axis=0)
            dims = u_ijk.max(axis=0) - self.lo + 1
            if float(np.prod(dims.astype(np.float64))) <= max_dense_cells:
                dtype = np.int16 if self.inst.max() < 2**15 - 1 else np.int32
                grid = np.full(tuple(int(x) for x in dims), -1, dtype)
                rel = u_ijk - self.lo
                grid[rel[:, 0], rel[:, 1], rel[:, 2]] = self.inst
                self.dense = grid
                # Flat table with one extra -1 entry that out-of-grid queries point at.
                self._flat = np.concatenate([grid.reshape(-1), np.array([-1], dtype)])
                if self.inst.max() < 254:
                    # the same table as uint8 ``instance + 1`` (0 none), for the label step's uint8 path
                    self._flat8 = (self._flat + 1).astype(np.uint8)

    def query_image(self, depth: np.ndarray, x0: int, y0: int, intr: Intrinsics, T_world_cam: np.ndarray,
                    voxel_size: float, mask: np.ndarray | None = None) -> np.ndarray:
        """Instance of the voxel each pixel of an image window falls in (dense grid only).

        Args:
            depth: (h, w) float32 depth (m) of the window, <= 0 or NaN where invalid.
            x0, y0: the window's top-left pixel in the image.
            intr: the image's intrinsics.
            T_world_cam: (4, 4) camera-to-world transform.
            voxel_size: voxel edge (m).
            mask: (h, w) bool pixels to query (default: those with depth).

        Returns:
            (h, w) int32 instances, -1 for none, invalid depth or outside ``mask``.
        """
        ok = depth > 0 if mask is None else mask.copy()
        if self.dense is None:
            v, u = np.nonzero(ok)
            out = np.full(depth.shape, -1, np.int32)
            pix = (v + y0) * intr.width + (u + x0)
            out[v, u] = self.query_pixels(pix, depth[v, u], intr, T_world_cam, voxel_size)
            return out
        lin = self._dense_index(depth, x0, y0, intr, T_world_cam, voxel_size, ok)
        return np.take(self._flat, lin).astype(np.int32, copy=False)

    def query_image_u8(self, depth: np.ndarray, x0: int, y0: int, intr: Intrinsics, T_world_cam: np.ndarray,
                       voxel_size: float, mask: np.ndarray) -> np.ndarray:
        """:meth:`query_image` as uint8 ``instance + 1`` (0 for none), for fewer than 254 instances.

        Returns:
            (h, w) uint8, the same answers as :meth:`query_image` plus one.
        """
        if self._flat8 is None:
            return (self.query_image(depth, x0, y0, intr, T_world_cam, voxel_size, mask) + 1).astype(np.uint8)
        lin = self._dense_index(depth, x0, y0, intr, T_world_cam, voxel_size, mask.copy())
        return np.take(self._flat8, lin)

    def _dense_index(self, depth: np.ndarray, x0: int, y0: int, intr: Intrinsics, T_world_cam: np.ndarray,
                     voxel_size: float, ok: np.ndarray) -> np.ndarray:
        """(h, w) int32 index into the flat dense table of each pixel's voxel (the extra -1 entry
        where outside the grid or ``ok`` is False; ``ok`` is overwritten)."""
        assert self.dense is not None
        h, w = depth.shape
        T = np.asarray(T_world_cam, np.float64)
        R = T[:3, :3] / voxel_size
        off = T[:3, 3] / voxel_size - self.lo
        rx = (np.arange(x0, x0 + w) - intr.cx) / intr.fx
        ry = (np.arange(y0, y0 + h) - intr.cy) / intr.fy
        dims = self.dense.shape
        lin = np.zeros((h, w), np.int32)
        c = np.empty((h, w), np.float32)
        ci = np.empty((h, w), np.int32)
        tmp = np.empty((h, w), bool)
        for a in range(3):
            outer_sum((R[a, 0] * rx).astype(np.float32), (R[a, 1] * ry + R[a, 2]).astype(np.float32), c)
            c *= depth
            c += np.float32(off[a])
            np.greater_equal(c, 0, out=tmp)
            ok &= tmp
            np.less(c, dims[a], out=tmp)
            ok &= tmp
            lin *= np.int32(dims[a])
            np.copyto(ci, c, casting="unsafe")  # truncation == floor where ok
            lin += ci
        np.logical_not(ok, out=ok)
        np.copyto(lin, np.int32(self._flat.size - 1), where=ok)
        return lin

    def query_pixels(self, pixel_index: np.ndarray, depth: np.ndarray, intr: Intrinsics, T_world_cam: np.ndarray,
                     voxel_size: float) -> np.ndarray:
        """Instance of the voxel each back-projected pixel falls in.

        Args:
            pixel_index: (P,) flat pixel indices ``v * W + u``.
            depth: (P,) float32 depth (m) of those pixels (> 0).
            intr: intrinsics.
            T_world_cam: (4, 4) camera-to-world transform.
            voxel_size: voxel edge (m).

        Returns:
            (P,) int32 instances, -1 for none.
        """
        P = pixel_index.shape[0]
        if self.keys.size == 0 or P == 0:
            return np.full(P, -1, np.int32)
        vv, uu = np.divmod(pixel_index, intr.width)
        T = np.asarray(T_world_cam, np.float64)
        R = T[:3, :3] / voxel_size
        # Coordinates relative to the lookup's origin (in voxels), so float32 keeps ~1e-4 voxel.
        off = T[:3, 3] / voxel_size - self.lo
        rx = (np.arange(intr.width) - intr.cx) / intr.fx
        ry = (np.arange(intr.height) - intr.cy) / intr.fy
        depth = np.asarray(depth, np.float32)
        if self.dense is None:
            ijk = np.empty((P, 3), np.int64)
            for a in range(3):
                w = (R[a, 0] * rx).astype(np.float32)[uu]
                w += (R[a, 1] * ry + R[a, 2]).astype(np.float32)[vv]
                w *= depth
                w += np.float32(off[a])
                ijk[:, a] = np.floor(w).astype(np.int64)
            return self.query(ijk + self.lo).astype(np.int32)
        dims = self.dense.shape
        lin = np.zeros(P, np.int64)
        ok = np.ones(P, bool)
        for a in range(3):
            w = (R[a, 0] * rx).astype(np.float32)[uu]
            w += (R[a, 1] * ry + R[a, 2]).astype(np.float32)[vv]
            w *= depth
            w += np.float32(off[a])
            ok &= w >= 0
            ok &= w < dims[a]
            lin *= dims[a]
            lin += w.astype(np.int64)  # truncation == floor where ok (w >= 0)
        out = np.full(P, -1, np.int32)
        out[ok] = self.dense.reshape(-1)[lin[ok]]
        return out

    def query(self, ijk: np.ndarray) -> np.ndarray:
        """(P,) int64 instance of each (P, 3) voxel index, -1 for none."""
        ijk = np.asarray(ijk, np.int64)
        out = np.full(ijk.shape[0], -1, np.int64)
        if self.keys.size == 0 or ijk.shape[0] == 0:
            return out
        if self.dense is not None:
            rel = ijk - self.lo
            dims = np.asarray(self.dense.shape)
            ok = np.all((rel >= 0) & (rel < dims), axis=1)
            r = rel[ok]
            out[ok] = self.dense[r[:, 0], r[:, 1], r[:, 2]]
            return out
        k = pack_keys(ijk)
        pos = np.minimum(np.searchsorted(self.keys, k), self.keys.size - 1)
        hit = self.keys[pos] == k
        out[hit] = self.inst[pos[hit]]
        return out


@dataclass
class RenderSet:
    """The instances of one map, prepared for rendering into many frames.

    Attributes:
        centres: (V, 3) float64 voxel centres (m, world), grouped by instance.
        instance: (V,) int64 instance (row of the map's :class:`Instances`) of each voxel.
        offsets: (U+1,) int64 voxel ranges per instance.
        corners: (U, 8, 3) float64 corners of each instance's bounding box (m, world).
        voxel_size: voxel edge (m).
        lookup: voxel -> instance membership (dilated), None to skip the membership test.
    """

    centres: np.ndarray
    instance: np.ndarray
    offsets: np.ndarray
    corners: np.ndarray
    voxel_size: float
    lookup: VoxelLookup | None = None

    @property
    def num_instances(self) -> int:
        return int(self.offsets.shape[0] - 1)

    @staticmethod
    def from_instances(instances: Instances, membership_dilation: int | None = 1) -> "RenderSet":
        """Prepare the instances of a map.

        Args:
            instances: the map's instances (rows are the ids rendered).
            membership_dilation: voxels of dilation of the membership test (None: no test).
        """
        if len(instances) >= 2**ID_BITS:
            raise ValueError(f"at most {2**ID_BITS - 1} instances per map can be rendered, got {len(instances)}")
        corners = _box_corners(instances.aabb_min, instances.aabb_max)
        lookup = None
        if membership_dilation is not None:
            lookup = VoxelLookup(instances.voxel_keys, instances.voxel_instance(), membership_dilation)
        return RenderSet(instances.voxel_centres(), instances.voxel_instance(), instances.offsets.copy(),
                         corners, float(instances.voxel_size), lookup)


def _box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(U, 8, 3) corners of the boxes ``[lo, hi]`` ((U, 3) each)."""
    sel = np.array([[(i >> a) & 1 for a in range(3)] for i in range(8)], bool)  # (8, 3)
    return np.where(sel[None], hi[:, None, :], lo[:, None, :]) if len(lo) else np.zeros((0, 8, 3))


def instances_in_view(instances: Instances, intr: Intrinsics, T_world_cam: np.ndarray, near: float = 0.05,
                      margin: float = 0.0) -> np.ndarray:
    """Which instances may show in a frame (conservative: never False for one that does).

    Args:
        instances: the instances.
        intr: the frame's intrinsics.
        T_world_cam: (4, 4) camera-to-world transform.
        near: points nearer than this (m) to the camera do not count.
        margin: grow each instance's box by this much (m) on every side first.

    Returns:
        (U,) bool: the grown box may intersect the camera's view.
    """
    T = np.asarray(T_world_cam, np.float64)
    corners = _box_corners(instances.aabb_min - margin, instances.aabb_max + margin)
    return _visible_corners(corners, T[:3, :3], T[:3, 3], intr, near)


def _visible_instances(rs: RenderSet, R: np.ndarray, t: np.ndarray, intr: Intrinsics, near: float) -> np.ndarray:
    """(U,) bool: the instance's box may be in view (conservative)."""
    return _visible_corners(rs.corners, R, t, intr, near)


def _visible_corners(corners: np.ndarray, R: np.ndarray, t: np.ndarray, intr: Intrinsics, near: float) -> np.ndarray:
    """(U,) bool: the box with these (U, 8, 3) world corners may be in view (conservative)."""
    if len(corners) == 0:
        return np.zeros(0, bool)
    pc = (corners - t) @ R  # world -> camera: R^T (p - t)
    z = pc[..., 2]
    ahead = z > near
    keep = ahead.any(axis=1)
    all_ahead = ahead.all(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = pc[..., 0] / z * intr.fx + intr.cx
        v = pc[..., 1] / z * intr.fy + intr.cy
    pad = 1.0
    outside = ((u < -pad).all(axis=1) | (u > intr.width - 1 + pad).all(axis=1)
               | (v < -pad).all(axis=1) | (v > intr.height - 1 + pad).all(axis=1))
    # The x/y planes test is only valid when every corner is in front of the camera.
    keep &= ~(all_ahead & outside)
    return keep


@dataclass
class ZBuffer:
    """A frame's z-buffer of splats, as ranks of their keys (see :func:`render_zbuffer`).

    The keys ``round(z / Z_QUANTUM) * 2**ID_BITS + instance`` of the frame's splats are replaced
    by their ranks among the frame's distinct keys (a monotone map, so min-filters give the same
    nearest splat): the min-filters then run on ``uint16`` (up to 65535 distinct keys) or
    ``float32`` images instead of ``float64``, several times less memory traffic.

    Attributes:
        ranks: (H, W) uint16 / float32 / float64 rank of the nearest splat's key at each pixel;
            ``len(keys) - 1`` (the empty key's rank) where none.
        keys: (R+1,) float64 the distinct keys, ascending, :data:`EMPTY_KEY` last.
        window: ``(x0, y0, x1, y1)`` (inclusive) bounding all splats, None when nothing is in view.
        instances: (M,) int64 sorted instances (rows) with at least one splat in the image.
    """

    ranks: np.ndarray
    keys: np.ndarray
    window: tuple[int, int, int, int] | None
    instances: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def key_image(self) -> np.ndarray:
        """(H, W) float64 keys (:data:`EMPTY_KEY` where empty)."""
        return self.keys[self.ranks.astype(np.int64, copy=False)]


def _rank_dtype(n: int) -> type:
    """Smallest dtype that OpenCV's min-filter takes and that holds ranks ``0..n`` exactly."""
    if n < 2**16:
        return np.uint16
    if n < 2**24:
        return np.float32
    return np.float64


def render_zbuffer(rs: RenderSet, intr: Intrinsics, T_world_cam: np.ndarray, splat_scale: float = 1.0,
                   near: float = 0.05) -> ZBuffer:
    """Z-buffer of the instance voxels rendered as square splats (module docstring, steps 1-3).

    Args:
        rs: the prepared instances.
        intr: the frame's intrinsics.
        T_world_cam: (4, 4) camera-to-world transform.
        splat_scale: splat side in units of the voxel's projected size.
        near: voxels nearer than this (m) are skipped.

    Returns:
        The z-buffer (key ranks, key table, window).
    """
    H, W = intr.height, intr.width
    T = np.asarray(T_world_cam, np.float64)
    R, t = T[:3, :3], T[:3, 3]
    vis = _visible_instances(rs, R, t, intr, near)
    empty = np.array([EMPTY_KEY])
    if not vis.any():
        return ZBuffer(np.zeros((H, W), np.uint16), empty, None)
    if vis.all():
        pts, inst = rs.centres, rs.instance
    else:
        sel = np.repeat(vis, np.diff(rs.offsets))
        pts, inst = rs.centres[sel], rs.instance[sel]
    pc = (pts - t) @ R
    z = pc[:, 2]
    ok = z > near
    pc, z, inst = pc[ok], z[ok], inst[ok]
    u = np.rint(pc[:, 0] / z * intr.fx + intr.cx)
    v = np.rint(pc[:, 1] / z * intr.fy + intr.cy)
    side = splat_scale * max(intr.fx, intr.fy) * rs.voxel_size / z
    h = np.maximum(np.ceil((side - 1.0) * 0.5), 0).astype(np.int64)
    inside = (u + h >= 0) & (u - h <= W - 1) & (v + h >= 0) & (v - h <= H - 1)
    if not inside.any():
        return ZBuffer(np.zeros((H, W), np.uint16), empty, None)
    u, v, z, inst, h = u[inside].astype(np.int64), v[inside].astype(np.int64), z[inside], inst[inside], h[inside]
    key = np.rint(z / Z_QUANTUM) * _ID_SCALE + inst
    uk, rank = np.unique(key, return_inverse=True)
    dtype = _rank_dtype(uk.size)
    rank = rank.astype(dtype)
    empty_rank = dtype(uk.size)
    rank_img: np.ndarray = np.full((H, W), empty_rank, dtype)
    lev = _level_of(h)
    scale = _scale_of(lev)
    window = None
    for sc in np.unique(scale).tolist():
        m = scale == sc
        win = _splat_cascade(rank_img, u[m], v[m], rank[m], lev[m], int(sc), empty_rank)
        if win is not None:
            window = win if window is None else (min(window[0], win[0]), min(window[1], win[1]),
                                                 max(window[2], win[2]), max(window[3], win[3]))
    return ZBuffer(rank_img, np.append(uk, EMPTY_KEY), window, np.unique(inst))


def render_keys(rs: RenderSet, intr: Intrinsics, T_world_cam: np.ndarray, splat_scale: float = 1.0,
                near: float = 0.05) -> tuple[np.ndarray, tuple[int, int, int, int] | None]:
    """Z-buffer keys of the instance voxels rendered as square splats (arguments as :func:`render_zbuffer`).

    Returns:
        keys: (H, W) float64 ``round(z / Z_QUANTUM) * 2**ID_BITS + instance`` of the nearest
            splat at each pixel, :data:`EMPTY_KEY` where none (see :func:`decode_keys`).
        window: ``(x0, y0, x1, y1)`` (inclusive) bounding all splats, None when nothing is in view.
    """
    zb = render_zbuffer(rs, intr, T_world_cam, splat_scale, near)
    return zb.key_image(), zb.window


def decode_keys(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Instance and depth of z-buffer keys.

    Args:
        keys: (...) float64 keys from :func:`render_keys`.

    Returns:
        instance: (...) int32, -1 where empty; z: (...) float32 voxel-centre depth (m), huge where
        empty (so that no depth agrees with it).
    """
    k = keys.astype(np.int64)  # exact: keys are integers < 2**53
    inst = (k & _ID_MASK).astype(np.int32)
    inst[inst == _ID_MASK] = -1
    z = (k >> ID_BITS).astype(np.float32)
    z *= np.float32(Z_QUANTUM)
    return inst, z


def render_instances(rs: RenderSet, intr: Intrinsics, T_world_cam: np.ndarray, splat_scale: float = 1.0,
                     near: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Z-buffered render of the instance voxels as square splats (arguments as :func:`render_zbuffer`).

    Returns:
        instance: (H, W) int32 nearest instance at each pixel, -1 where none.
        z: (H, W) float32 depth (m) of that voxel's centre, 0 where none.
    """
    keys, _ = render_keys(rs, intr, T_world_cam, splat_scale, near)
    inst, z = decode_keys(keys)
    z[inst < 0] = 0
    return inst, z


def _scale_of(h: np.ndarray) -> np.ndarray:
    """Grid coarsening of splats of half-width ``h``: 1 below 8, then ``2**floor(log2(h / 4))``."""
    h = np.asarray(h, np.int64)
    out = np.ones(h.shape, np.int64)
    big = h >= 8
    if big.any():
        out[big] = np.left_shift(1, np.floor(np.log2(h[big] / 4.0)).astype(np.int64))
    return out


def _splat_cascade(key_img: np.ndarray, u: np.ndarray, v: np.ndarray, key: np.ndarray, h: np.ndarray,
                   scale: int = 1, empty: float | int = EMPTY_KEY) -> tuple[int, int, int, int] | None:
    """Min-composite square splats of several half-widths with one canvas (in place).

    A min-filter with a ``2a+1`` square followed by one with a ``2b+1`` square is a min-filter
    with a ``2(a+b)+1`` square, and min-filters commute with taking the minimum of images. So
    the splats are written in order of decreasing half-width, each level followed by a filter
    of the difference to the next one: every splat ends up filtered by exactly its own
    half-width, for a total kernel width of ``max(h)`` instead of ``sum(h)``.

    With ``scale > 1`` the canvas is ``scale`` times coarser (half-widths ``ceil(h / scale)``,
    which cover at least the full-resolution squares) and upsampled (nearest) at the end: large
    splats cost a fraction, their edges moving outwards by less than ``scale`` pixels
    (``scale <= h / 4``).

    ``key_img`` and ``key`` share a dtype that :func:`cv2.erode` takes (keys or their ranks);
    ``empty`` is the value of an empty pixel, larger than every key.

    Returns:
        The image window ``(x0, y0, x1, y1)`` (inclusive) written, None if none.
    """
    H, W = key_img.shape
    hmax = int(h.max())
    x0, x1 = max(int(u.min()) - hmax, 0), min(int(u.max()) + hmax, W - 1)
    y0, y1 = max(int(v.min()) - hmax, 0), min(int(v.max()) + hmax, H - 1)
    if x0 > x1 or y0 > y1:
        return None
    cw, ch = x1 - x0 + 1 + 2 * hmax, y1 - y0 + 1 + 2 * hmax
    cu, cv = u - (x0 - hmax), v - (y0 - hmax)
    ok = (cu >= 0) & (cu < cw) & (cv >= 0) & (cv < ch)
    s = max(int(scale), 1)
    cu, cv, key, hc = cu[ok] // s, cv[ok] // s, key[ok], -(-h[ok] // s)
    gw, gh = -(-cw // s), -(-ch // s)
    canvas = np.full((gh, gw), empty, key_img.dtype)
    levels = np.unique(hc)[::-1]
    order = np.argsort(-hc, kind="stable")
    bounds = np.flatnonzero(np.diff(hc[order])) + 1
    for k, grp in enumerate(np.split(order, bounds)):
        np.minimum.at(canvas, (cv[grp], cu[grp]), key[grp])
        step = int(levels[k] - (levels[k + 1] if k + 1 < levels.size else 0))
        if step > 0:
            canvas = cv2.erode(canvas, np.ones((2 * step + 1, 2 * step + 1), np.uint8),
                               borderType=cv2.BORDER_CONSTANT, borderValue=float(empty))
    if s > 1:
        canvas = cv2.resize(canvas, (gw * s, gh * s), interpolation=cv2.INTER_NEAREST)
    out = key_img[y0:y1 + 1, x0:x1 + 1]
    np.minimum(out, canvas[hmax:hmax + (y1 - y0 + 1), hmax:hmax + (x1 - x0 + 1)], out=out)
    return x0, y0, x1, y1


def occlusion_test(zbuffer: ZBuffer, depth: np.ndarray, intr: Intrinsics, T_world_cam: np.ndarray,
                   lookup: VoxelLookup | None, voxel_size: float, tolerance: float, tolerance_rel: float,
                   invalid_depth: str = "drop") -> np.ndarray:
    """Labels of the pixels covered by splats (see the module docstring, step 4).

    Args:
        zbuffer: the frame's z-buffer from :func:`render_zbuffer`.
        depth: (H, W) float32 frame depth (m), 0 or NaN = invalid.
        intr: the frame's intrinsics.
        T_world_cam: (4, 4) camera-to-world transform.
        lookup: voxel -> instance membership (None: depth agreement only).
        voxel_size: voxel edge (m) of the lookup.
        tolerance: absolute depth tolerance (m).
        tolerance_rel: relative depth tolerance (fraction of ``z``, < 1).
        invalid_depth: ``"drop"`` or ``"keep"`` (the nearest splat's instance) pixels without depth.

    Returns:
        (H, W) int32 labels, -1 where no instance is visible.
    """
    out = np.full(zbuffer.ranks.shape, -1, np.int32)
    if zbuffer.window is None:
        return out
    x0, y0, x1, y1 = zbuffer.window
    win = (slice(y0, y1 + 1), slice(x0, x1 + 1))
    # decode the (few) distinct keys once, then look the window's ranks up
    inst_of, z_of = decode_keys(zbuffer.keys)
    thr_of = np.float32(tolerance) + np.float32(tolerance_rel) * z_of  # per key, as it would be per pixel
    r = zbuffer.ranks[win]
    r = r if r.dtype == np.uint16 else r.astype(np.int64)
    inst = np.take(inst_of, r)  # np.take: faster than fancy indexing for small-int indices
    cov = inst >= 0
    dd = np.asarray(depth, np.float32)[win]
    valid = dd > 0  # False for NaN too
    # Empty pixels have a huge z: no depth agrees with them.
    diff = np.subtract(dd, np.take(z_of, r))
    np.abs(diff, out=diff)
    agree = np.less_equal(diff, np.take(thr_of, r))
    agree &= valid
    if invalid_depth == "keep":
        agree |= cov & ~valid
    res = np.where(agree, inst, np.int32(-1))
    if lookup is not None and lookup.keys.size:
        member = lookup.query_image(dd, x0, y0, intr, T_world_cam, voxel_size, valid & cov)
        np.copyto(res, member, where=member >= 0)
    out[win] = res
    return out


@dataclass
class FrameProjection:
    """The instances visible in one frame.

    Attributes:
        labels: (H, W) int32 instance (map row) at each pixel, -1 none; only kept instances. None
            in a projection kept for reuse without its label image (only the rerun recording reads it).
        ids: (N,) int64 kept instances, ascending.
        areas: (N,) int64 their pixel counts.
        boxes: (N, 4) float64 tight boxes ``x, y, w, h`` (px, COCO xywh; x + w exclusive).
        rles: N COCO compressed RLEs of the masks.
        touched: (M,) int64 sorted instances that the frame's result depends on: those with a
            splat in the image or a pixel from the membership test (kept or not); None when
            unknown. A projection stays valid after dropping instances none of which it touched.
    """

    labels: np.ndarray | None
    ids: np.ndarray
    areas: np.ndarray
    boxes: np.ndarray
    rles: list[dict]
    touched: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.ids.shape[0])


def project_frame(rs: RenderSet, depth: np.ndarray, intr: Intrinsics, T_world_cam: np.ndarray, *,
                  min_area: float, depth_tolerance: float = 0.10, depth_tolerance_rel: float = 0.02,
                  invalid_depth: str = "drop", splat_scale: float = 1.0, near: float = 0.05) -> FrameProjection:
    """Render, occlusion-test and filter the instances of a map in one frame.

    Args:
        rs: the prepared instances.
        depth: (H, W) float32 frame depth (m), 0 = invalid.
        intr: the frame's intrinsics.
        T_world_cam: (4, 4) camera-to-world transform.
        min_area: projections with fewer pixels (after the occlusion test) are dropped.
        depth_tolerance, depth_tolerance_rel, invalid_depth: see :func:`occlusion_test`.
        splat_scale, near: see :func:`render_keys`.

    Returns:
        The kept projections (label image, ids, areas, boxes and RLEs).
    """
    if depth.shape != (intr.height, intr.width):
        raise ValueError(f"depth shape {depth.shape} does not match the intrinsics {intr.width}x{intr.height}")
    zb = render_zbuffer(rs, intr, T_world_cam, splat_scale, near)
    if zb.window is not None and rs.num_instances < 254:
        return _project_u8(rs, zb, depth, intr, T_world_cam, min_area, depth_tolerance, depth_tolerance_rel,
                           invalid_depth)
    lab = occlusion_test(zb, depth, intr, T_world_cam, rs.lookup, rs.voxel_size, depth_tolerance,
                         depth_tolerance_rel, invalid_depth)
    counts = np.bincount(lab.reshape(-1) + 1, minlength=rs.num_instances + 1)[1:]
    # every membership answer is in the label image (it overrides the depth test)
    touched = np.union1d(zb.instances, np.flatnonzero(counts)).astype(np.int64)
    ids = np.flatnonzero(counts >= max(min_area, 1)).astype(np.int64)
    if ids.size == 0:
        lab[:] = -1
        return _empty(lab, touched)
    if ids.size < np.count_nonzero(counts):
        keep = np.zeros(rs.num_instances + 1, bool)
        keep[ids + 1] = True
        lab = np.where(keep[lab + 1], lab, np.int32(-1))
    rles, boxes, areas = encode_label_image(lab, ids)
    return FrameProjection(lab, ids, areas, boxes, rles, touched)


def _empty(lab: np.ndarray, touched: np.ndarray | None = None) -> FrameProjection:
    return FrameProjection(lab, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 4)), [], touched)


def _occlusion_u8(zb: ZBuffer, depth: np.ndarray, intr: Intrinsics, T_world_cam: np.ndarray, lookup: VoxelLookup | None,
                  voxel_size: float, tolerance: float, tolerance_rel: float, invalid_depth: str) -> np.ndarray:
    """:func:`occlusion_test` in the z-buffer's window as uint8 ``label + 1`` (fewer than 254 instances).

    The same float32 arithmetic as :func:`occlusion_test` (so the same labels), with one byte per
    pixel instead of four and the tolerance computed from the depth image instead of a second table
    look-up.

    Returns:
        (h, w) uint8 ``label + 1`` (0 where no instance is visible) over ``zb.window``.
    """
    assert zb.window is not None
    x0, y0, x1, y1 = zb.window
    win = (slice(y0, y1 + 1), slice(x0, x1 + 1))
    inst_of, z_of = decode_keys(zb.keys)
    r = zb.ranks[win]
    r = r if r.dtype == np.uint16 else r.astype(np.int64)
    inst = np.take((inst_of + 1).astype(np.uint8), r)
    dd = np.asarray(depth, np.float32)[win]
    valid = dd > 0  # False for NaN too
    z = np.take(z_of, r)
    diff = np.subtract(dd, z)
    np.abs(diff, out=diff)
    z *= np.float32(tolerance_rel)  # the tolerance, float32 tolerance + tolerance_rel * z as in occlusion_test
    z += np.float32(tolerance)
    agree = np.less_equal(diff, z)
    agree &= valid
    if invalid_depth == "keep":
        agree |= (inst > 0) & ~valid
    res = inst * agree
    if lookup is not None and lookup.keys.size:
        member = lookup.query_image_u8(dd, x0, y0, intr, T_world_cam, voxel_size, valid & (inst > 0))
        np.copyto(res, member, where=member > 0)
    return res


def _project_u8(rs: RenderSet, zb: ZBuffer, depth: np.ndarray, intr: Intrinsics, T_world_cam: np.ndarray,
                min_area: float, tolerance: float, tolerance_rel: float, invalid_depth: str) -> FrameProjection:
    """The rest of :func:`project_frame` on uint8 labels (fewer than 254 instances, something in view):
    histogram, min-area filter and label image by OpenCV look-ups, RLEs from the uint8 image."""
    assert zb.window is not None
    x0, y0, x1, y1 = zb.window
    res = _occlusion_u8(zb, depth, intr, T_world_cam, rs.lookup, rs.voxel_size, tolerance, tolerance_rel,
                        invalid_depth)
    U = rs.num_instances
    counts = cv2.calcHist([res], [0], None, [256], [0, 256]).reshape(-1)[1:U + 1].astype(np.int64)
    touched = np.union1d(zb.instances, np.flatnonzero(counts)).astype(np.int64)
    ids = np.flatnonzero(counts >= max(min_area, 1)).astype(np.int64)
    lab = np.full((intr.height, intr.width), -1, np.int32)
    if ids.size == 0:
        return _empty(lab, touched)
    lut8 = np.zeros(256, np.uint8)
    lut8[ids + 1] = ids + 1
    lut32 = np.full(256, -1, np.int32)
    lut32[ids + 1] = ids
    win = (slice(y0, y1 + 1), slice(x0, x1 + 1))
    lab[win] = cv2.LUT(res, lut32)
    full = np.zeros((intr.height, intr.width), np.uint8)
    full[win] = cv2.LUT(res, lut8)
    rles, boxes, areas = encode_label_image(full, ids + 1)
    return FrameProjection(lab, ids, areas, boxes, rles, touched)
