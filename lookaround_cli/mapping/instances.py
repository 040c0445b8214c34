"""3D object instances: 26-connected components of same-class voxels of the semantic map.

Instance order is canonical: by the smallest voxel key of each instance (lexicographic
``(i, j, k)``), so the same map always gives the same ids, whichever labelling path ran.
"""

from __future__ import annotations

from dataclasses import dataclass

import cc3d
import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from lookaround_cli.mapping.config import ClassRule
from lookaround_cli.mapping.voxel_map import (KEY_OFFSET, PROB_SCALE, SemanticVoxelMap, VoxelArrays, classify_voxels,
                                              pack_keys, unpack_keys)

# The 13 neighbour offsets with (dx, dy, dz) lexicographically positive: together with their
# negatives, the 26-neighbourhood; each undirected edge is generated once.
HALF_26 = np.array([(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
                     if (dx, dy, dz) > (0, 0, 0)], dtype=np.int64)


@dataclass
class Instances:
    """The instances of a map, struct-of-arrays; instance ``u`` is row ``u`` (its id).

    Attributes:
        classes: (U,) int64 class in ``1..K``.
        mean_probs: (U, K+1) float64 consistent probabilities: the mean of all observations of
            the instance's voxels (sum of their probability vectors / total observation count).
        obs_count: (U,) int64 total observation count over the instance's voxels.
        voxel_count: (U,) int64 number of voxels.
        aabb_min: (U, 3) float64 lower corner (m) of the axis-aligned box of the voxels (outer faces).
        aabb_max: (U, 3) float64 upper corner (m).
        centroid: (U, 3) float64 mean of the voxel centres (m), unweighted.
        voxel_keys: (V,) int64 keys of all instance voxels, grouped by instance, key order within.
        offsets: (U+1,) int64; instance ``u`` owns ``voxel_keys[offsets[u]:offsets[u+1]]``.
        voxel_size: voxel edge (m).
    """

    classes: np.ndarray
    mean_probs: np.ndarray
    obs_count: np.ndarray
    voxel_count: np.ndarray
    aabb_min: np.ndarray
    aabb_max: np.ndarray
    centroid: np.ndarray
    voxel_keys: np.ndarray
    offsets: np.ndarray
    voxel_size: float

    def __len__(self) -> int:
        return int(self.classes.shape[0])

    @property
    def ids(self) -> np.ndarray:
        """(U,) int64 instance ids (0..U-1, unique within this map)."""
        return np.arange(len(self), dtype=np.int64)

    def keys_of(self, u: int) -> np.ndarray:
        """Voxel keys of instance ``u``."""
        return self.voxel_keys[self.offsets[u]:self.offsets[u + 1]]

    def voxel_instance(self) -> np.ndarray:
        """(V,) int64 instance of each entry of :attr:`voxel_keys`."""
        return np.repeat(self.ids, self.voxel_count)

    def voxel_centres(self) -> np.ndarray:
        """(V,) -> (V, 3) float64 centres (m) of :attr:`voxel_keys`."""
        return (unpack_keys(self.voxel_keys) + 0.5) * self.voxel_size

    def instance_of(self, keys: np.ndarray) -> np.ndarray:
        """Instance of each voxel key (-1 for keys that belong to no instance).

        Args:
            keys: (M,) int64 voxel keys.

        Returns:
            (M,) int64 instance ids.
        """
        keys = np.asarray(keys, np.int64)
        if self.voxel_keys.size == 0:
            return np.full(keys.shape, -1, np.int64)
        order = np.argsort(self.voxel_keys, kind="stable")
        sk = self.voxel_keys[order]
        pos = np.minimum(np.searchsorted(sk, keys), sk.size - 1)
        return np.where(sk[pos] == keys, self.voxel_instance()[order][pos], -1)

    def subset(self, keep: np.ndarray) -> "Instances":
        """The instances where ``keep`` (U,) bool is true, renumbered 0.. in their order."""
        keep = np.asarray(keep, bool)
        rows = np.flatnonzero(keep)
        vox = np.repeat(keep, self.voxel_count)
        counts = self.voxel_count[rows]
        return Instances(self.classes[rows], self.mean_probs[rows], self.obs_count[rows], counts,
                         self.aabb_min[rows], self.aabb_max[rows], self.centroid[rows], self.voxel_keys[vox],
                         np.concatenate([[0], np.cumsum(counts)]).astype(np.int64), self.voxel_size)

    @staticmethod
    def empty(num_channels: int, voxel_size: float) -> "Instances":
        z3 = np.zeros((0, 3))
        return Instances(np.zeros(0, np.int64), np.zeros((0, num_channels)), np.zeros(0, np.int64),
                         np.zeros(0, np.int64), z3, z3.copy(), z3.copy(), np.zeros(0, np.int64),
                         np.zeros(1, np.int64), voxel_size)


def _canonical(labels: np.ndarray) -> np.ndarray:
    """Renumber arbitrary component labels 0..n-1 by first occurrence (inputs in key order)."""
    _, first, inv = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(first.size, np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)
    return rank[inv.reshape(-1)]


def _label_dense(ijk: np.ndarray, classes: np.ndarray) -> np.ndarray:
    lo = ijk.min(axis=0)
    rel = ijk - lo
    dims = tuple(int(x) for x in rel.max(axis=0) + 1)
    dtype = np.uint8 if classes.max() < 256 else np.uint16
    grid = np.zeros(dims, dtype=dtype, order="F")
    sub = (rel[:, 0], rel[:, 1], rel[:, 2])
    grid[sub] = classes
    lab = cc3d.connected_components(grid, connectivity=26)
    return lab[sub].astype(np.int64)


def _label_sparse(keys: np.ndarray, ijk: np.ndarray, classes: np.ndarray) -> np.ndarray:
    """26-connected same-class components on the voxel graph (no dense grid); keys sorted."""
    n = keys.size
    rows, cols = [], []
    for off in HALF_26:
        nb = ijk + off
        ok = np.all((nb >= -KEY_OFFSET) & (nb < KEY_OFFSET), axis=1)
        src = np.flatnonzero(ok)
        nk = pack_keys(nb[src])
        pos = np.minimum(np.searchsorted(keys, nk), n - 1)
        hit = (keys[pos] == nk) & (classes[pos] == classes[src])
        rows.append(src[hit])
        cols.append(pos[hit])
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    g = sparse.coo_matrix((np.ones(r.size, np.int8), (r, c)), shape=(n, n)).tocsr()
    _, lab = csgraph.connected_components(g, directed=False)
    return lab.astype(np.int64)


def label_components(keys: np.ndarray, classes: np.ndarray, max_dense_cells: int = 64 * 2**20) -> np.ndarray:
    """26-connected components of same-class voxels.

    Args:
        keys: (M,) int64 sorted voxel keys, all of object classes.
        classes: (M,) int64 classes (> 0).
        max_dense_cells: run ``cc3d`` on a dense grid over the voxels' bounding box when it has at
            most this many cells, else an equivalent sparse-graph labelling.

    Returns:
        (M,) int64 component of each voxel, numbered 0..n-1 by first voxel in key order.
    """
    if keys.size == 0:
        return np.zeros(0, np.int64)
    ijk = unpack_keys(keys)
    cells = float(np.prod((ijk.max(axis=0) - ijk.min(axis=0) + 1).astype(np.float64)))
    lab = _label_dense(ijk, classes) if cells <= max_dense_cells else _label_sparse(keys, ijk, classes)
    return _canonical(lab)


def extract_instances(vmap: SemanticVoxelMap, rule: ClassRule | None = None, min_voxels: int | None = None,
                      max_dense_cells: int | None = None, min_height: float | None = None) -> Instances:
    """The instances of a voxel map.

    Args:
        vmap: the semantic voxel map.
        rule: voxel class rule (default: the map's ``config.class_rule``).
        min_voxels: smallest instance kept (default: ``config.min_instance_voxels``).
        max_dense_cells: see :func:`label_components` (default: ``config.max_dense_cells``).
        min_height: voxels whose centre lies below this world height (m, z up) are treated as
            background (the floor under the objects); None keeps every voxel.

    Returns:
        The instances, background voxels dropped, components under ``min_voxels`` dropped.
    """
    cfg = vmap.config
    min_voxels = cfg.min_instance_voxels if min_voxels is None else int(min_voxels)
    max_dense_cells = cfg.max_dense_cells if max_dense_cells is None else int(max_dense_cells)
    v = vmap.voxels()
    cls_all = vmap.voxel_classes(rule)
    fg = cls_all > 0
    if min_height is not None:
        fg &= v.centres[:, 2] >= min_height
    sel = np.flatnonzero(fg)
    if sel.size == 0:
        return Instances.empty(vmap.num_channels, vmap.voxel_size)
    keys, cls = v.keys[sel], cls_all[sel]
    comp = label_components(keys, cls, max_dense_cells)
    size = np.bincount(comp)
    kept = size >= min_voxels
    if not kept.any():
        return Instances.empty(vmap.num_channels, vmap.voxel_size)
    new_id = np.full(size.size, -1, np.int64)
    new_id[kept] = np.arange(int(kept.sum()))
    inst = new_id[comp]
    m = inst >= 0
    sel, cls, inst = sel[m], cls[m], inst[m]
    order = np.argsort(inst, kind="stable")
    sel, cls, inst = sel[order], cls[order], inst[order]
    voxel_count = np.bincount(inst)
    return instances_from_rows(v, sel, voxel_count, vmap.voxel_size, classes=cls[np.cumsum(voxel_count) - voxel_count])


def instances_from_rows(v: VoxelArrays, rows: np.ndarray, voxel_count: np.ndarray, voxel_size: float,
                        classes: np.ndarray | None = None, rule: ClassRule = "max",
                        include_background: bool = False) -> Instances:
    """Instances made of consecutive runs of map voxels: their sums, bounds and (optionally) classes.

    Args:
        v: the map's voxels (:meth:`SemanticVoxelMap.voxels`).
        rows: (S,) rows of ``v`` of every instance's voxels, instance 0's first, each instance's
            in key order.
        voxel_count: (U,) voxels per instance (``rows`` holds ``voxel_count[0]`` rows of instance 0...).
        voxel_size: voxel edge (m).
        classes: (U,) the instances' classes 1..K; None: the class rule ``rule`` over each
            instance's voxels as one (:func:`~lookaround_cli.mapping.voxel_map.classify_voxels` of
            their per-class maxima and mean probabilities, ``include_background`` as there; so an
            instance may come out as background, 0).
        rule: see ``classes``.
        include_background: see ``classes``.

    Returns:
        The instances (consistent probabilities = the mean of their voxels' observations).
    """
    offsets = np.concatenate([[0], np.cumsum(voxel_count)]).astype(np.int64)
    starts = offsets[:-1]
    obs = np.add.reduceat(v.counts[rows], starts)
    psum = np.add.reduceat(v.prob_fixed[rows].astype(np.float64), starts, axis=0) / PROB_SCALE
    mean_probs = psum / np.maximum(obs, 1)[:, None]
    if classes is None:
        classes = classify_voxels(np.maximum.reduceat(v.prob_max[rows], starts, axis=0), mean_probs, rule,
                                  include_background)
    ijk = v.ijk[rows]
    return Instances(
        classes=np.asarray(classes, np.int64).copy(),
        mean_probs=mean_probs,
        obs_count=obs,
        voxel_count=voxel_count.astype(np.int64),
        aabb_min=np.minimum.reduceat(ijk, starts, axis=0) * voxel_size,
        aabb_max=(np.maximum.reduceat(ijk, starts, axis=0) + 1) * voxel_size,
        centroid=np.add.reduceat(v.centres[rows], starts, axis=0) / voxel_count[:, None],
        voxel_keys=v.keys[rows],
        offsets=offsets,
        voxel_size=voxel_size,
    )


__all__ = ["HALF_26", "Instances", "extract_instances", "instances_from_rows", "label_components"]
