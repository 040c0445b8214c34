"""Disagreement of instances and the top-down disagreement map (the policy's reward).

Disagreement of an instance ``u`` (paper): ``s(u) = -sum_c p_c(u) log p_c(u)``, the entropy in
nats (natural log) of its mean probability vector over all K+1 entries, background included
(``0 log 0 = 0``); it lies in ``[0, log(K+1)]``.

Top-down map: the world x-y plane (z up) cut into square cells. An instance projects onto every
cell that contains the x-y centre of at least one of its voxels; each cell holds the sum of the
scores of the instances that project onto it, **each instance counted once per cell** however many
of its voxels lie in that cell's column. The reward is the sum of the map, i.e.
``sum_u s(u) * (number of cells u covers)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lookaround_cli.mapping.instances import Instances


def entropy(p: np.ndarray, axis: int = -1) -> np.ndarray:
    """Shannon entropy in nats of probability vectors (renormalised to sum to 1).

    Args:
        p: (..., C) non-negative vectors.
        axis: the class axis.

    Returns:
        (...) float64 entropies; 0 for a one-hot vector and for an all-zero vector.
    """
    p = np.asarray(p, dtype=np.float64)
    s = p.sum(axis=axis, keepdims=True)
    q = np.divide(p, s, out=np.zeros_like(p), where=s > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(q > 0, q * np.log(q), 0.0)
    return np.maximum(-t.sum(axis=axis), 0.0)


def instance_disagreement(instances: Instances) -> np.ndarray:
    """(U,) float64 disagreement (entropy in nats of the mean probabilities) of each instance."""
    return entropy(instances.mean_probs)


@dataclass
class TopDownMap:
    """A top-down grid over the world x-y plane.

    Attributes:
        values: (ny, nx) float64; ``values[iy, ix]`` covers
            ``x in [x0 + ix * cell, x0 + (ix + 1) * cell)``, ``y in [y0 + iy * cell, ...)``.
            Row index grows with world y (flip rows to draw north up).
        origin: (2,) float64 world ``(x0, y0)`` (m) of the lower corner of cell ``[0, 0]``.
        cell: cell edge (m).
    """

    values: np.ndarray
    origin: np.ndarray
    cell: float

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.values.shape[0]), int(self.values.shape[1])

    def total(self) -> float:
        """Sum of all cells (the reward when this is the disagreement map)."""
        return float(self.values.sum())

    def cell_index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cells of world points.

        Args:
            xy: (N, 2) world x, y (m).

        Returns:
            ix, iy: (N,) int64 cell indices; inside: (N,) bool, the point lies on the grid.
        """
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        ix = np.floor((xy[:, 0] - self.origin[0]) / self.cell).astype(np.int64)
        iy = np.floor((xy[:, 1] - self.origin[1]) / self.cell).astype(np.int64)
        ny, nx = self.shape
        return ix, iy, (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(nx,) x and (ny,) y world coordinates (m) of the cell centres."""
        ny, nx = self.shape
        return (self.origin[0] + (np.arange(nx) + 0.5) * self.cell,
                self.origin[1] + (np.arange(ny) + 0.5) * self.cell)


def grid_for(instances: Instances, cell: float, margin_cells: int = 0) -> tuple[np.ndarray, tuple[int, int]]:
    """Origin and shape of a grid aligned to multiples of ``cell`` that covers all instance voxels.

    Returns:
        origin: (2,) world (x0, y0) (m); shape: (ny, nx).
    """
    if instances.voxel_keys.size == 0:
        return np.zeros(2), (0, 0)
    xy = instances.voxel_centres()[:, :2]
    lo = np.floor(xy.min(axis=0) / cell) - margin_cells
    hi = np.floor(xy.max(axis=0) / cell) + margin_cells
    shape = (int(hi[1] - lo[1]) + 1, int(hi[0] - lo[0]) + 1)
    return lo * cell, shape


def instance_footprints(instances: Instances, grid: TopDownMap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The distinct cells each instance projects onto.

    Args:
        instances: the instances.
        grid: the grid (its values are not used).

    Returns:
        inst, iy, ix: (F,) int64 arrays, one entry per distinct (instance, cell) pair on the grid.
    """
    if instances.voxel_keys.size == 0:
        z = np.zeros(0, np.int64)
        return z, z, z
    ix, iy, inside = grid.cell_index(instances.voxel_centres()[:, :2])
    inst = instances.voxel_instance()
    ny, nx = grid.shape
    flat = (inst[inside] * ny + iy[inside]) * nx + ix[inside]
    flat = np.unique(flat)
    inst_u, rest = np.divmod(flat, ny * nx)
    iy_u, ix_u = np.divmod(rest, nx)
    return inst_u, iy_u, ix_u


def topdown_disagreement(instances: Instances, scores: np.ndarray | None = None, cell: float = 0.05,
                         origin: np.ndarray | None = None, shape: tuple[int, int] | None = None) -> TopDownMap:
    """The top-down disagreement map.

    Args:
        instances: the map's instances.
        scores: (U,) per-instance scores (default: :func:`instance_disagreement`).
        cell: cell edge (m); the paper's default is 5 cm (``MapConfig.topdown_cell``).
        origin: (2,) world (x0, y0) of cell [0, 0] (default: from :func:`grid_for`).
        shape: (ny, nx) (default: from :func:`grid_for`). Instance cells outside the grid are
            dropped, and so do not count in :meth:`TopDownMap.total`.

    Returns:
        The map; each cell the sum of the scores of the instances projecting onto it, each
        instance once per cell.
    """
    if scores is None:
        scores = instance_disagreement(instances)
    scores = np.asarray(scores, dtype=np.float64)
    if scores.shape != (len(instances),):
        raise ValueError(f"scores must be ({len(instances)},), got {scores.shape}")
    if origin is None or shape is None:
        o, s = grid_for(instances, cell)
        origin = o if origin is None else origin
        shape = s if shape is None else shape
    grid = TopDownMap(np.zeros(shape, np.float64), np.asarray(origin, dtype=np.float64).reshape(2), float(cell))
    inst, iy, ix = instance_footprints(instances, grid)
    if inst.size:
        ny, nx = grid.shape
        grid.values[:] = np.bincount(iy * nx + ix, weights=scores[inst], minlength=ny * nx).reshape(ny, nx)
    return grid


def disagreement_reward(instances: Instances, cell: float = 0.05) -> float:
    """Total disagreement ``r_t = sum_ij H_t[i, j]`` over an unbounded grid (the policy's reward)."""
    return topdown_disagreement(instances, cell=cell).total()
