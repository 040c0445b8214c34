"""Ground-truth navigability of a scene: where the agent's cylinder may stand.

The grid is the world x-y plane (z up), indexed ``[iy, ix]`` with ``iy`` growing with y; cell
``(iy, ix)`` covers ``x in [origin_x + ix * cell, origin_x + (ix + 1) * cell)`` and likewise in y.
A cell is *traversable* when floor is present under its centre and no surface passes through it
inside the body band ``[floor_z + step_m, floor_z + height_m]``. This is the simulator's own
ground truth (used for collisions, start poses and test viewpoints); the agent's map is built
separately from its depth (:mod:`lookaround_cli.mapping.occupancy`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from lookaround_cli.errors import InputError
from lookaround_cli.geometry.grid2d import GridCells


@dataclass
class NavGrid(GridCells):
    """Traversable floor cells.

    Attributes:
        origin: (2,) world x, y of the outer corner of cell (0, 0) (m).
        cell_m: cell size (m).
        traversable: (H, W) bool.
        floor_z: floor height (m).
        step_m: obstacles lower than this above the floor are stepped over (m).
        height_m: top of the body band (m above the floor).
    """

    origin: np.ndarray
    cell_m: float
    traversable: np.ndarray
    floor_z: float = 0.0
    step_m: float = 0.05
    height_m: float = 1.25
    _clearance: np.ndarray | None = field(default=None, repr=False)
    _free: dict = field(default_factory=dict, repr=False)

    @property
    def shape(self) -> tuple[int, int]:
        return self.traversable.shape

    def clearance(self) -> np.ndarray:
        """(H, W) float32 distance (m) from each cell centre to the nearest non-traversable cell centre."""
        if self._clearance is None:
            pad = np.pad(self.traversable, 1, constant_values=False)
            self._clearance = (ndimage.distance_transform_edt(pad)[1:-1, 1:-1] * self.cell_m).astype(np.float32)
        return self._clearance

    def free_mask(self, radius_m: float) -> np.ndarray:
        """(H, W) bool: cells where an agent of ``radius_m`` may stand, in the largest connected region.

        A margin of 1.5 cells makes the test conservative: any position inside a free cell keeps
        the whole cylinder clear of sampled surfaces.
        """
        key = round(float(radius_m), 4)
        if key not in self._free:
            ok = self.clearance() >= radius_m + 1.5 * self.cell_m
            lab, n = ndimage.label(ok, structure=np.ones((3, 3)))
            if n > 1:
                sizes = np.bincount(lab.ravel())
                sizes[0] = 0
                ok = lab == int(np.argmax(sizes))
            self._free[key] = ok
        return self._free[key]

    def is_free(self, xy: np.ndarray, radius_m: float) -> np.ndarray:
        """(N,) bool: may an agent of ``radius_m`` stand at each of the (N, 2) points."""
        iy, ix = self.world_to_cell(xy)
        h, w = self.shape
        inside = (iy >= 0) & (iy < h) & (ix >= 0) & (ix < w)
        out = np.zeros(len(iy), bool)
        out[inside] = self.free_mask(radius_m)[iy[inside], ix[inside]]
        return out

    def sample(self, rng: np.random.Generator, radius_m: float, n: int = 1) -> np.ndarray:
        """(n, 2) uniformly random free positions (cell centres plus sub-cell jitter).

        Raises:
            InputError: if the scene has no place where the agent fits.
        """
        free = np.flatnonzero(self.free_mask(radius_m))
        if len(free) == 0:
            raise InputError(f"the scene has no navigable floor for an agent of radius {radius_m} m")
        pick = free[rng.integers(len(free), size=n)]
        iy, ix = np.divmod(pick, self.shape[1])
        return self.cell_to_world(iy, ix) + rng.uniform(-0.25, 0.25, (n, 2)) * self.cell_m

    def free_area_m2(self, radius_m: float) -> float:
        return float(self.free_mask(radius_m).sum()) * self.cell_m ** 2

    def to_meta(self) -> dict:
        return {"origin": [float(self.origin[0]), float(self.origin[1])], "cell_m": float(self.cell_m),
                "floor_z": float(self.floor_z), "step_m": float(self.step_m), "height_m": float(self.height_m),
                "shape": list(self.shape)}


def _subdivide_in_band(tri: np.ndarray, lo: float, hi: float, max_edge: float) -> np.ndarray:
    """Split (M, 3, 3) triangles 1->4 until every edge is <= ``max_edge``; drop parts outside [lo, hi] in z."""
    out = []
    while len(tri):
        z = tri[:, :, 2]
        tri = tri[(z.max(1) >= lo) & (z.min(1) <= hi)]
        e = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2), axis=1)
        small = e <= max_edge
        out.append(tri[small])
        big = tri[~small]
        if not len(big):
            break
        a, b, c = big[:, 0], big[:, 1], big[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tri = np.concatenate([np.stack(t, 1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return np.concatenate(out) if out else np.zeros((0, 3, 3))


def iter_surface_points_in_band(vertices: np.ndarray, triangles: np.ndarray, lo: float, hi: float,
                                spacing: float, chunk: int = 100_000):
    """Yield (N_i, 3) float32 chunks of points on the mesh surface with lo <= z <= hi.

    Every triangle part inside the band is covered by samples no farther apart than ``spacing``.

    Args:
        vertices: (V, 3) positions (m).
        triangles: (M, 3) indices.
        lo, hi: z band (m).
        spacing: maximum gap between samples (m).
        chunk: triangles processed at a time (bounds memory).
    """
    V = np.asarray(vertices, np.float64)
    F = np.asarray(triangles, np.int64)
    k = 8
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    m = (i + j) <= k
    bary = (np.stack([i[m], j[m], k - i[m] - j[m]], 1).astype(np.float32) / k)[None]  # (1, P, 3)
    for s in range(0, len(F), chunk):
        tri = _subdivide_in_band(V[F[s:s + chunk]], lo, hi, k * spacing).astype(np.float32)
        for t in range(0, len(tri), 20_000):
            p = np.matmul(bary, tri[t:t + 20_000]).reshape(-1, 3)
            yield p[(p[:, 2] >= lo) & (p[:, 2] <= hi)]


def surface_points_in_band(vertices: np.ndarray, triangles: np.ndarray, lo: float, hi: float, spacing: float) -> np.ndarray:
    """All points of :func:`iter_surface_points_in_band` as one (N, 3) float32 array."""
    pts = list(iter_surface_points_in_band(vertices, triangles, lo, hi, spacing))
    return np.concatenate(pts) if pts else np.zeros((0, 3), np.float32)


def compute_nav_grid(vertices: np.ndarray, triangles: np.ndarray, floor_z: float = 0.0, cell_m: float = 0.025,
                     step_m: float = 0.05, height_m: float = 1.25, margin_m: float = 0.5,
                     raycasting_scene=None) -> NavGrid:
    """Compute the traversable floor of a mesh.

    Args:
        vertices: (V, 3) float positions (m), world z up.
        triangles: (M, 3) int indices.
        floor_z: floor height (m).
        cell_m: grid cell size (m).
        step_m: obstacles below ``floor_z + step_m`` are ignored (rugs, thresholds).
        height_m: top of the body band above the floor (m): the agent's height.
        margin_m: grid margin around the mesh's x-y bounds (m).
        raycasting_scene: an ``open3d.t.geometry.RaycastingScene`` of the same mesh (built when None).

    Returns:
        The grid.

    Raises:
        InputError: when the mesh has no floor at ``floor_z``.
    """
    import open3d as o3d

    V = np.asarray(vertices, np.float32)
    F = np.asarray(triangles)
    if len(F) == 0:
        raise InputError("the scene mesh has no triangles")
    lo_xy = V[:, :2].min(0) - margin_m
    hi_xy = V[:, :2].max(0) + margin_m
    w = int(math.ceil((hi_xy[0] - lo_xy[0]) / cell_m))
    h = int(math.ceil((hi_xy[1] - lo_xy[1]) / cell_m))
    grid = NavGrid(lo_xy.astype(np.float64), float(cell_m), np.zeros((h, w), bool), float(floor_z), float(step_m), float(height_m))
    # Floor: a short downward ray from just above the floor must hit a horizontal surface.
    if raycasting_scene is None:
        raycasting_scene = o3d.t.geometry.RaycastingScene()
        raycasting_scene.add_triangles(o3d.core.Tensor(V), o3d.core.Tensor(F.astype(np.uint32)))
    iy, ix = np.mgrid[0:h, 0:w]
    xy = grid.cell_to_world(iy.ravel(), ix.ravel())
    z0 = floor_z + step_m
    rays = np.zeros((len(xy), 6), np.float32)
    rays[:, 0:2] = xy
    rays[:, 2] = z0
    rays[:, 5] = -1.0
    hit = raycasting_scene.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy()
    nz = np.abs(hit["primitive_normals"].numpy()[:, 2])
    floor = (t <= step_m + 0.05) & (nz > 0.7)
    if not floor.any():
        raise InputError(f"the mesh has no horizontal floor near z = {floor_z} m; pass the right floor height")
    # Obstacles: surface samples inside the body band.
    occ = np.zeros(h * w, bool)
    ox, oy = np.float32(grid.origin[0]), np.float32(grid.origin[1])
    inv = np.float32(1.0 / cell_m)
    for pts in iter_surface_points_in_band(V, F, floor_z + step_m, floor_z + height_m, 0.7 * cell_m):
        pix = ((pts[:, 0] - ox) * inv).astype(np.int64)
        piy = ((pts[:, 1] - oy) * inv).astype(np.int64)
        ok = (piy >= 0) & (piy < h) & (pix >= 0) & (pix < w)
        occ[piy[ok] * w + pix[ok]] = True
    grid.traversable = floor.reshape(h, w) & ~occ.reshape(h, w)
    return grid
