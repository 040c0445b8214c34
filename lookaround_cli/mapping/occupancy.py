"""Top-down explored/obstacle grid built incrementally from the robot's own depth and pose.

The grid lies in the world x-y plane (z up), indexed ``[iy, ix]`` with ``iy`` growing with y:
cell ``(iy, ix)`` covers ``x in [origin_x + ix * cell, origin_x + (ix + 1) * cell)`` and likewise
in y. Every valid depth pixel is back-projected to the world; its height above the floor decides
what it says about its cell:

* below ``obstacle_min_m``: floor, the cell is *explored*;
* in ``[obstacle_min_m, obstacle_max_m]``: an obstacle hit, the cell is *explored* and counts a hit;
* above ``obstacle_max_m`` (ceiling, overhead lamps): ignored.

A cell is an *obstacle* once it has ``min_obstacle_hits`` hits (or was marked by a collision), and
*free* when explored and not an obstacle. The grid grows when points fall outside it. This one
implementation serves the simulator's planner, the exploration policies and the labelling steps
(which draw their top-down maps in the same frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.geometry.grid2d import GridCells


def near_cells(mask: np.ndarray, radius_m: float, cell_m: float) -> np.ndarray:
    """(H, W) bool: cells whose centre lies within ``radius_m`` of the centre of a ``mask`` cell.

    The same cells as ``ndimage.distance_transform_edt(~mask) * cell_m <= radius_m`` (the exact
    Euclidean distance to the nearest mask cell is the smallest ``sqrt(dy^2 + dx^2)`` over the
    mask cells, computed here with the same float64 expression per offset), as a dilation of the
    mask by that disc of offsets: about 10x faster on planning windows. Cells outside the array
    count as not in the mask, as for the distance transform.

    Args:
        mask: (H, W) bool.
        radius_m: radius (m).
        cell_m: cell size (m).
    """
    mask = np.asarray(mask, bool)
    if not mask.any():
        return np.zeros(mask.shape, bool)
    k = int(math.floor(radius_m / cell_m)) + 1
    dy, dx = np.mgrid[-k:k + 1, -k:k + 1]
    disc = np.sqrt((dy * dy + dx * dx).astype(np.float64)) * cell_m <= radius_m
    return cv2.dilate(np.ascontiguousarray(mask).view(np.uint8), disc.view(np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)


@dataclass
class OccupancyConfig:
    """Occupancy-grid parameters (metres).

    Attributes:
        cell_m: cell size.
        obstacle_min_m: lowest obstacle height above the floor (lower points are floor).
        obstacle_max_m: highest obstacle height above the floor (higher points are ignored).
        floor_min_m: points farther below the floor than this are ignored (noise, holes).
        min_depth_m, max_depth_m: depth range used.
        pixel_stride: use every n-th pixel in each direction.
        min_obstacle_hits: hits needed before a cell counts as an obstacle.
        initial_size_m: side of the initial square grid, centred on the first pose.
        grow_margin_m: extra room added when the grid grows.
    """

    cell_m: float = 0.05
    obstacle_min_m: float = 0.1
    obstacle_max_m: float = 1.3
    floor_min_m: float = 0.25
    min_depth_m: float = 0.1
    max_depth_m: float = 5.0
    pixel_stride: int = 2
    min_obstacle_hits: int = 2
    initial_size_m: float = 16.0
    grow_margin_m: float = 4.0


class OccupancyGrid(GridCells):
    """An incrementally built top-down map.

    Args:
        config: parameters.
        origin: world (x, y) of the corner of cell (0, 0) (m); default: a grid centred on
            ``center``.
        center: world (x, y) the initial grid is centred on (m).
        floor_z: world height of the floor (m); heights are measured from it.

    Attributes:
        obstacle_hits: (H, W) uint16 number of obstacle-band points seen in each cell.
        explored: (H, W) bool cells that any observation (or the robot's own body) covered.
        collision: (H, W) bool cells marked blocked by a collision.
        version: increases whenever the map changes (planners cache on it).
    """

    def __init__(self, config: OccupancyConfig | None = None, origin: tuple[float, float] | None = None,
                 center: tuple[float, float] = (0.0, 0.0), floor_z: float = 0.0) -> None:
        self.config = cfg = config or OccupancyConfig()
        n = int(math.ceil(cfg.initial_size_m / cfg.cell_m))
        if origin is None:
            origin = (center[0] - n * cfg.cell_m / 2, center[1] - n * cfg.cell_m / 2)
        self.origin = np.asarray(origin, np.float64)
        self.floor_z = float(floor_z)
        self.obstacle_hits = np.zeros((n, n), np.uint16)
        self.explored = np.zeros((n, n), bool)
        self.collision = np.zeros((n, n), bool)
        self.version = 0
        self._ray_cache: dict[Intrinsics, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    # ------------------------------------------------------------------ geometry
    @property
    def cell_m(self) -> float:
        return self.config.cell_m

    @property
    def shape(self) -> tuple[int, int]:
        return self.explored.shape

    def in_bounds(self, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        h, w = self.shape
        return (iy >= 0) & (iy < h) & (ix >= 0) & (ix < w)

    def ensure_contains(self, xy_min: np.ndarray, xy_max: np.ndarray) -> bool:
        """Grow the grid so the world box ``[xy_min, xy_max]`` fits; returns True if it grew."""
        c = self.cell_m
        h, w = self.shape
        lo = np.floor((np.asarray(xy_min, float) - self.origin) / c).astype(int)
        hi = np.floor((np.asarray(xy_max, float) - self.origin) / c).astype(int)
        if lo[0] >= 0 and lo[1] >= 0 and hi[0] < w and hi[1] < h:
            return False
        m = int(math.ceil(self.config.grow_margin_m / c))
        pad_x0 = m if lo[0] < 0 else 0
        pad_x0 += max(-lo[0], 0)
        pad_y0 = m + max(-lo[1], 0) if lo[1] < 0 else 0
        pad_x1 = m + max(hi[0] - (w - 1), 0) if hi[0] >= w else 0
        pad_y1 = m + max(hi[1] - (h - 1), 0) if hi[1] >= h else 0
        pads = ((pad_y0, pad_y1), (pad_x0, pad_x1))
        self.obstacle_hits = np.pad(self.obstacle_hits, pads)
        self.explored = np.pad(self.explored, pads)
        self.collision = np.pad(self.collision, pads)
        self.origin = self.origin - np.array([pad_x0, pad_y0]) * c
        self.version += 1
        return True

    # ------------------------------------------------------------------ layers
    @property
    def obstacle(self) -> np.ndarray:
        """(H, W) bool obstacle cells."""
        return (self.obstacle_hits >= self.config.min_obstacle_hits) | self.collision

    @property
    def free(self) -> np.ndarray:
        """(H, W) bool explored cells that are not obstacles."""
        return self.explored & ~self.obstacle

    @property
    def unknown(self) -> np.ndarray:
        return ~self.explored

    def explored_area_m2(self) -> float:
        return float(self.explored.sum()) * self.cell_m ** 2

    def frontier(self, min_unknown_cells: int = 12) -> np.ndarray:
        """(H, W) bool free cells with an unexplored 4-neighbour (the edge of the known map).

        Unexplored pockets smaller than ``min_unknown_cells`` (gaps between sparse far-away depth
        samples) do not make frontiers.
        """
        unk = ~self.explored
        if min_unknown_cells > 1:
            lab, n = ndimage.label(unk)
            if n:
                sizes = np.bincount(lab.ravel())
                small = sizes < min_unknown_cells
                small[0] = False
                unk = unk & ~small[lab]
        near = np.zeros_like(unk)
        near[1:, :] |= unk[:-1, :]
        near[:-1, :] |= unk[1:, :]
        near[:, 1:] |= unk[:, :-1]
        near[:, :-1] |= unk[:, 1:]
        return self.free & near

    # ------------------------------------------------------------------ updates
    def _rays(self, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = self._ray_cache.get(intr)
        if r is None:
            s = max(int(self.config.pixel_stride), 1)
            v, u = np.mgrid[0:intr.height:s, 0:intr.width:s]
            r = (v.ravel() * intr.width + u.ravel(), ((u.ravel() - intr.cx) / intr.fx).astype(np.float32),
                 ((v.ravel() - intr.cy) / intr.fy).astype(np.float32))
            self._ray_cache[intr] = r
        return r

    def integrate(self, depth_m: np.ndarray, intr: Intrinsics, T_world_cam: np.ndarray) -> int:
        """Add one depth image.

        Args:
            depth_m: (H, W) float depth (m), 0 or NaN invalid.
            intr: its intrinsics.
            T_world_cam: (4, 4) camera-to-world pose (optical frame).

        Returns:
            Number of cells that became explored.
        """
        cfg = self.config
        idx, xn, yn = self._rays(intr)
        z = np.asarray(depth_m, np.float32).reshape(-1)[idx]
        ok = np.isfinite(z) & (z > cfg.min_depth_m) & (z < cfg.max_depth_m)
        if not ok.any():
            return 0
        z, xn, yn = z[ok], xn[ok], yn[ok]
        T = np.asarray(T_world_cam, np.float64)
        R, t = T[:3, :3].astype(np.float32), T[:3, 3].astype(np.float32)
        # Explicit products instead of a BLAS matmul (whose spinning worker threads would slow the
        # ray caster running next to it).
        x, y = xn * z, yn * z
        pw = np.stack([x * R[i, 0] + y * R[i, 1] + z * R[i, 2] + t[i] for i in range(3)], 1)
        hgt = pw[:, 2] - np.float32(self.floor_z)
        keep = (hgt >= -cfg.floor_min_m) & (hgt <= cfg.obstacle_max_m)
        pw, hgt = pw[keep], hgt[keep]
        if not len(pw):
            return 0
        self.ensure_contains(pw[:, :2].min(0), pw[:, :2].max(0))
        iy, ix = self.world_to_cell(pw[:, :2])
        h, w = self.shape
        flat = iy * w + ix
        before = int(self.explored.sum())
        self.explored.reshape(-1)[flat] = True
        obs = hgt >= cfg.obstacle_min_m
        if obs.any():
            counts = np.bincount(flat[obs], minlength=h * w).reshape(h, w)
            self.obstacle_hits = np.minimum(self.obstacle_hits.astype(np.int64) + counts, 65535).astype(np.uint16)
        self.version += 1
        return int(self.explored.sum()) - before

    def mark_visited(self, xy: np.ndarray, radius_m: float) -> None:
        """Mark the disc the robot stands on as explored (the camera cannot see right below it)."""
        self.ensure_contains(np.asarray(xy) - radius_m, np.asarray(xy) + radius_m)
        disc = self.disc_cells(np.asarray(xy, float), radius_m)
        self.explored[disc] = True
        self.version += 1

    def mark_collision(self, xy: np.ndarray, yaw: float, radius_m: float, depth_m: float = 0.05) -> None:
        """Block the cells just ahead of a robot that bumped into something it did not see."""
        c, s = math.cos(yaw), math.sin(yaw)
        ahead = np.asarray(xy, float) + (radius_m + depth_m / 2) * np.array([c, s])
        self.ensure_contains(ahead - radius_m, ahead + radius_m)
        # A thin strip across the heading, half as wide as the robot (so a bump at a door jamb
        # does not wall off the door).
        offs = np.linspace(-radius_m / 2, radius_m / 2, max(int(radius_m / (self.cell_m / 2)), 2))
        pts = ahead[None, :] + offs[:, None] * np.array([-s, c])[None, :]
        iy, ix = self.world_to_cell(pts)
        self.collision[iy, ix] = True
        self.version += 1

    def disc_cells(self, xy: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Indices ``(iy, ix)`` of the in-bounds cells whose centre is within ``radius_m`` of ``xy``."""
        r = int(math.ceil(radius_m / self.cell_m)) + 1
        iy0, ix0 = self.world_to_cell(xy[None, :])
        dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
        iy, ix = iy0[0] + dy.ravel(), ix0[0] + dx.ravel()
        cen = self.cell_to_world(iy, ix)
        ok = (np.linalg.norm(cen - xy[None, :], axis=1) <= radius_m) & self.in_bounds(iy, ix)
        return iy[ok], ix[ok]

    # ------------------------------------------------------------------ derived maps
    def inflated_obstacles(self, radius_m: float) -> np.ndarray:
        """(H, W) bool: cells within ``radius_m`` of an obstacle (where a robot centre must not go)."""
        return near_cells(self.obstacle, radius_m, self.cell_m)

    def to_image(self, path_xy: np.ndarray | None = None) -> np.ndarray:
        """(H, W, 3) uint8 picture, north up: unknown grey, free white, obstacles black, frontier blue."""
        img = np.full(self.shape + (3,), 128, np.uint8)
        img[self.free] = 255
        img[self.obstacle & self.explored] = 0
        img[self.collision] = (200, 0, 0)
        img[self.frontier()] = (80, 140, 255)
        if path_xy is not None and len(path_xy):
            iy, ix = self.world_to_cell(np.asarray(path_xy))
            ok = self.in_bounds(iy, ix)
            img[iy[ok], ix[ok]] = (255, 140, 0)
        return img[::-1].copy()
