"""Consolidation of instances that one object was split into (co-detection merge).

The paper's instances are 26-connected components of same-class voxels. When a detector's
mistakes depend on the viewpoint, an object's faces seen mostly from "bad" directions take
another class than the rest, and the object falls apart into touching instances of different
classes (each then projected as its own, partial, pseudo-label).

A detector that confuses classes still segments whole objects, so the detections themselves say
which pieces belong together. Two touching instances are merged when the detections that see one
of them are, for the most part, detections of the other (their masks lie mostly on the other:
the piece is a face of the other's object), or when most detections cover both with a large
share each (two halves of one object). A distinct small object on a larger one (a plant on a
table) dominates its own detections and stays apart. The merged instance's consistent
probabilities are the mean of all its observations, its class the configured rule over all of
its voxels (``"mean"``: argmax of those probabilities over object classes; ``"max"``: the
paper's highest-score rule). See :func:`codetection_groups` for the thresholds.

During the map pass :class:`CoDetections` keeps, for every detection, a sample of the voxels its
mask hits (the same pixels as the map: eroded, in depth range, outliers removed); afterwards
:func:`consolidate` counts, per pair of instances, the detections covering both.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.mapping.config import ClassRule, MapConfig
from lookaround_cli.mapping.instances import HALF_26, Instances, instances_from_rows
from lookaround_cli.mapping.voxel_map import SemanticVoxelMap, mask_points, pack_keys, unpack_keys, world_points



class CoDetections:
    """Per-detection voxel samples, collected frame by frame.

    Args:
        config: the map's configuration (pixel selection and voxel size).
        samples: voxels kept per detection (pixels evenly spaced over the kept mask pixels).
    """

    def __init__(self, config: MapConfig, samples: int = 128, work_pixels: int = 160 * 120) -> None:
        self.config = config
        self.samples = int(samples)
        self.work_pixels = int(work_pixels)
        self._keys: list[np.ndarray] = []
        self._det: list[np.ndarray] = []
        self.num_detections = 0

    def add_frame(self, depth: np.ndarray, intr: Intrinsics, T_world_cam: np.ndarray, dets: FrameDetections) -> None:
        """Record the detections of one frame (the same ones that went into the map)."""
        n = len(dets)
        if n == 0:
            return
        # Work on a regular subsample of the pixels (about work_pixels of them): a sample of the
        # voxels is all that is needed. The erosion kernel shrinks with the image (rounded up to
        # an odd size, so it still removes at least as much of the mask's border).
        stride = max(1, int(round(np.sqrt(depth.size / max(self.work_pixels, 1)))))
        cfg = self.config
        if stride > 1:
            depth = depth[::stride, ::stride]
            intr = Intrinsics(intr.fx / stride, intr.fy / stride, intr.cx / stride, intr.cy / stride,
                              depth.shape[1], depth.shape[0])
            dets = FrameDetections(dets.masks[:, ::stride, ::stride], dets.class_probs, dets.scores, dets.labels)
            k = cfg.erosion_kernel
            if k > 1:
                k = -(-k // stride)
                cfg = replace(cfg, erosion_kernel=k + 1 - k % 2)
        pix, det, z = mask_points(depth, intr, dets, cfg)
        if pix.size:
            counts = np.bincount(det, minlength=n)
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            m = np.minimum(counts, self.samples)
            owner = np.repeat(np.arange(n), m)
            k = np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m)
            sel = starts[owner] + (k * counts[owner]) // np.maximum(m[owner], 1)
            pts = world_points(pix[sel], z[sel], intr, T_world_cam)
            self._keys.append(pack_keys(np.floor(pts / self.config.voxel_size).astype(np.int64)))
            self._det.append((owner + self.num_detections).astype(np.int32))
        self.num_detections += n

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(S,) voxel keys and (S,) detection index of every sample."""
        if not self._keys:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate(self._keys), np.concatenate(self._det).astype(np.int64)


@dataclass
class Consolidation:
    """What :func:`consolidate` did.

    Attributes:
        groups: (U_old,) new instance of each old instance.
        merges: number of old instances merged into another.
        coverage: (U_old,) detections covering each old instance.
    """

    groups: np.ndarray
    merges: int
    coverage: np.ndarray


def touching_pairs(inst: Instances) -> np.ndarray:
    """(P, 2) int64 pairs ``a < b`` of instances with 26-adjacent voxels."""
    if len(inst) < 2:
        return np.zeros((0, 2), np.int64)
    ijk = unpack_keys(inst.voxel_keys)
    own = inst.voxel_instance()
    pairs = []
    for off in HALF_26:
        other = inst.instance_of(pack_keys(ijk + off))
        hit = (other >= 0) & (other != own)
        if hit.any():
            a, b = own[hit], other[hit]
            pairs.append(np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1))
    if not pairs:
        return np.zeros((0, 2), np.int64)
    return np.unique(np.concatenate(pairs), axis=0)


def codetection_groups(inst: Instances, keys: np.ndarray, det: np.ndarray, min_samples: int = 3,
                       min_share: float = 0.15, min_ratio: float = 0.5, absorb_ratio: float = 0.7,
                       min_codetections: int = 2) -> Consolidation:
    """Which instances to merge.

    A detection *hits* an instance when at least ``min_samples`` of its voxel samples fall in it;
    its *dominant* instance is the one with most of its samples. Two touching instances ``a``,
    ``b`` are merged when either

    - (a piece of an object) at least ``min_codetections`` and at least ``absorb_ratio`` of the
      detections hitting ``a`` are dominated by ``b``, and ``a`` dominates at most
      ``1 - absorb_ratio`` of them (the detections that see ``a`` are detections of ``b``'s
      object; a distinct small object on a larger one dominates its own detections); or
    - (two comparable halves) at least ``min_codetections`` and ``min_ratio * min(cover(a),
      cover(b))`` detections *cover* both, covering meaning at least ``min_share`` of the
      detection's samples.

    Merges are transitive (union-find).

    Args:
        inst: the instances.
        keys: (S,) voxel keys of the detections' samples.
        det: (S,) detection of each sample.
        min_samples, min_share, min_ratio, absorb_ratio, min_codetections: thresholds above.

    Returns:
        The grouping.
    """
    U = len(inst)
    groups = np.arange(U, dtype=np.int64)
    if U < 2 or keys.size == 0:
        return Consolidation(groups, 0, np.zeros(U, np.int64))
    own = inst.instance_of(keys)
    per_det = np.bincount(det)
    ok = own >= 0
    pair, cnt = np.unique(det[ok] * U + own[ok], return_counts=True)
    d, u = np.divmod(pair, U)
    # Dominant instance of each detection (most samples; ties to the lower id).
    order = np.lexsort((u, -cnt, d))
    first = np.ones(order.size, bool)
    first[1:] = d[order][1:] != d[order][:-1]
    dom = np.full(per_det.size, -1, np.int64)
    dom[d[order][first]] = u[order][first]
    hit = cnt >= min_samples
    dh, uh = d[hit], u[hit]
    n_hit = np.bincount(uh, minlength=U)
    n_dom = np.bincount(dom[dom >= 0], minlength=U)
    n_dom_hit = np.bincount(uh[dom[dh] == uh], minlength=U)
    # (a, b) -> detections hitting a that b dominates.
    hb = dom[dh]
    sel = (hb >= 0) & (hb != uh)
    dominated: dict[tuple[int, int], int] = {}
    for a, b in zip(uh[sel].tolist(), hb[sel].tolist()):
        dominated[(a, b)] = dominated.get((a, b), 0) + 1
    cov = cnt >= np.maximum(min_samples, min_share * per_det[d])
    dc, uc = d[cov], u[cov]
    coverage = np.bincount(uc, minlength=U)
    co: dict[tuple[int, int], int] = {}
    o2 = np.argsort(dc, kind="stable")
    dc, uc = dc[o2], uc[o2]
    for grp in np.split(uc, np.flatnonzero(np.diff(dc)) + 1):
        if grp.size < 2:
            continue
        g = np.sort(grp)
        for i in range(g.size):
            for j in range(i + 1, g.size):
                key = (int(g[i]), int(g[j]))
                co[key] = co.get(key, 0) + 1
    parent = np.arange(U)

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    def absorbs(a: int, b: int) -> bool:  # a is a piece of b's object
        n = dominated.get((a, b), 0)
        return n >= min_codetections and n >= absorb_ratio * n_hit[a] and n_dom_hit[a] <= (1 - absorb_ratio) * n_hit[a]

    merges = 0
    for a, b in touching_pairs(inst).tolist():
        n = co.get((a, b), 0)
        both = n >= min_codetections and n >= min_ratio * min(coverage[a], coverage[b])
        if both or absorbs(a, b) or absorbs(b, a):
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
                merges += 1
    roots = np.array([find(i) for i in range(U)])
    _, groups = np.unique(roots, return_inverse=True)
    del n_dom
    return Consolidation(groups.astype(np.int64), merges, coverage)


def merge_instances(vmap: SemanticVoxelMap, inst: Instances, groups: np.ndarray, rule: ClassRule = "mean") -> Instances:
    """Instances whose members are merged by ``groups`` (old instance -> new instance).

    Args:
        vmap: the map the instances come from.
        inst: the instances.
        groups: (U,) new instance of each old one (0..U'-1).
        rule: class of a merged instance, the voxel class rule over all of its voxels
            (:func:`~lookaround_cli.mapping.voxel_map.classify_voxels`): ``"mean"`` (argmax of the
            mean probabilities) or ``"max"`` (the class with the highest single probability); over
            object classes only unless the map's ``rule_includes_background``, when background
            may win and the merged instance is dropped.

    Returns:
        The merged instances, in canonical order (by smallest voxel key); unmerged ones unchanged.
    """
    if len(inst) == 0 or np.array_equal(groups, np.arange(len(inst))):
        return inst
    v = vmap.voxels()
    new_of_voxel = groups[inst.voxel_instance()]
    # Canonical order: by the smallest voxel key of each merged instance.
    first_key = np.full(int(groups.max()) + 1, np.iinfo(np.int64).max)
    np.minimum.at(first_key, new_of_voxel, inst.voxel_keys)
    rank = np.empty_like(first_key)
    rank[np.argsort(first_key, kind="stable")] = np.arange(first_key.size)
    nid = rank[new_of_voxel]
    order = np.lexsort((inst.voxel_keys, nid))
    merged = instances_from_rows(v, vmap.lookup(inst.voxel_keys[order]), np.bincount(nid[order]), inst.voxel_size,
                                 rule=rule, include_background=vmap.config.rule_includes_background)
    # With ``rule_includes_background`` a merged instance can be background as a whole: it is none.
    return merged if merged.classes.all() else merged.subset(merged.classes > 0)
