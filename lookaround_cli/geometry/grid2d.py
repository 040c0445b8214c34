"""Cells of a regular grid on the world x-y plane (z up), indexed ``[iy, ix]`` with ``iy`` growing with y.

Cell ``(iy, ix)`` covers ``x in [origin_x + ix * cell_m, origin_x + (ix + 1) * cell_m)`` and likewise
in y. The robot's occupancy grid (:mod:`lookaround_cli.mapping.occupancy`) and the simulator's
navigability grid (:mod:`lookaround_cli.sim.navigation`) share this indexing.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


def world_to_cell(xy: np.ndarray, origin: np.ndarray, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell indices of world points.

    Args:
        xy: (N, 2) (or (2,)) world x, y (m).
        origin: (2,) world x, y of the outer corner of cell (0, 0) (m).
        cell_m: cell size (m).

    Returns:
        iy, ix: (N,) int64 cell indices, possibly outside the grid.
    """
    xy = np.atleast_2d(np.asarray(xy, np.float64))
    ix = np.floor((xy[:, 0] - origin[0]) / cell_m).astype(np.int64)
    iy = np.floor((xy[:, 1] - origin[1]) / cell_m).astype(np.int64)
    return iy, ix


def cell_to_world(iy: np.ndarray, ix: np.ndarray, origin: np.ndarray, cell_m: float) -> np.ndarray:
    """World x, y of cell centres.

    Args:
        iy, ix: (N,) cell indices.
        origin: (2,) world x, y of the outer corner of cell (0, 0) (m).
        cell_m: cell size (m).

    Returns:
        (N, 2) float64 world x, y (m).
    """
    return np.stack([origin[0] + (np.asarray(ix) + 0.5) * cell_m,
                     origin[1] + (np.asarray(iy) + 0.5) * cell_m], axis=-1)


class _Placed(Protocol):
    @property
    def origin(self) -> np.ndarray: ...

    @property
    def cell_m(self) -> float: ...


class GridCells:
    """Mixin of a grid class with ``origin`` ((2,) m, the outer corner of cell (0, 0)) and ``cell_m`` (m)."""

    def world_to_cell(self: _Placed, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices ``(iy, ix)`` (int64, possibly outside the grid) of (N, 2) world points."""
        return world_to_cell(xy, self.origin, self.cell_m)

    def cell_to_world(self: _Placed, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        """(N, 2) world x, y of cell centres."""
        return cell_to_world(iy, ix, self.origin, self.cell_m)
