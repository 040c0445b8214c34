"""Triangle-mesh primitives and a builder that tags every triangle with an instance and a material.

All primitives are built in a local frame (metres, z up) and placed with :func:`place`. Triangles
are wound counter-clockwise seen from outside (outward normals), so closed primitives are
watertight boxes, cylinders and ellipsoids.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

_BOX_FACES = np.array([
    [0, 2, 1], [0, 3, 2],  # bottom (z-)
    [4, 5, 6], [4, 6, 7],  # top (z+)
    [0, 1, 5], [0, 5, 4],  # y-
    [2, 3, 7], [2, 7, 6],  # y+
    [1, 2, 6], [1, 6, 5],  # x+
    [3, 0, 4], [3, 4, 7],  # x-
], dtype=np.int64)


def box(size: tuple[float, float, float], center: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box.

    Args:
        size: (sx, sy, sz) edge lengths (m).
        center: (3,) centre (m).

    Returns:
        vertices (8, 3) float64 and triangles (12, 3) int64.
    """
    sx, sy, sz = (float(s) / 2.0 for s in size)
    v = np.array([[-sx, -sy, -sz], [sx, -sy, -sz], [sx, sy, -sz], [-sx, sy, -sz],
                  [-sx, -sy, sz], [sx, -sy, sz], [sx, sy, sz], [-sx, sy, sz]]) + np.asarray(center, float)
    return v, _BOX_FACES.copy()


def box_from_bounds(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box from its min and max corners (m)."""
    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    return box(tuple(hi_a - lo_a), tuple((lo_a + hi_a) / 2.0))


def quad(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A planar quad from 4 corners in counter-clockwise order seen from the front side."""
    return np.asarray(corners, float).reshape(4, 3), np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)


def cylinder(radius_bottom: float, radius_top: float, height: float, segments: int = 16,
             z0: float = 0.0, center_xy: tuple[float, float] = (0.0, 0.0), scale_xy: tuple[float, float] = (1.0, 1.0),
             caps: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Closed (tapered) cylinder along z.

    Args:
        radius_bottom, radius_top: radii at the bottom and the top (m); 0 gives a cone tip.
        height: length along z (m).
        segments: number of sides.
        z0: z of the bottom (m).
        center_xy: axis position (m).
        scale_xy: elliptic scaling of the cross-section.
        caps: close the ends.

    Returns:
        vertices (2n + 2, 3), triangles (4n, 3) (fewer without caps).
    """
    n = int(segments)
    a = np.arange(n) * (2.0 * math.pi / n)
    c, s = np.cos(a) * scale_xy[0], np.sin(a) * scale_xy[1]
    bottom = np.stack([center_xy[0] + radius_bottom * c, center_xy[1] + radius_bottom * s, np.full(n, z0)], 1)
    top = np.stack([center_xy[0] + radius_top * c, center_xy[1] + radius_top * s, np.full(n, z0 + height)], 1)
    centres = np.array([[center_xy[0], center_xy[1], z0], [center_xy[0], center_xy[1], z0 + height]])
    v = np.concatenate([bottom, top, centres])
    i = np.arange(n)
    j = (i + 1) % n
    side = np.concatenate([np.stack([i, j, n + j], 1), np.stack([i, n + j, n + i], 1)])
    tris = [side]
    if caps:
        cb, ct = 2 * n, 2 * n + 1
        tris.append(np.stack([np.full(n, cb), j, i], 1))
        tris.append(np.stack([np.full(n, ct), n + i, n + j], 1))
    return v, np.concatenate(tris).astype(np.int64)


def ellipsoid(radii: tuple[float, float, float], center: tuple[float, float, float] = (0.0, 0.0, 0.0),
              stacks: int = 8, slices: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Closed UV ellipsoid.

    Args:
        radii: (rx, ry, rz) semi-axes (m).
        center: (3,) centre (m).
        stacks, slices: tessellation (latitude bands, longitude sectors).
    """
    st, sl = int(stacks), int(slices)
    phi = np.linspace(0, math.pi, st + 1)[1:-1]  # interior latitudes
    th = np.arange(sl) * (2 * math.pi / sl)
    P, T = np.meshgrid(phi, th, indexing="ij")
    ring = np.stack([np.sin(P) * np.cos(T), np.sin(P) * np.sin(T), np.cos(P)], -1).reshape(-1, 3)
    v = np.concatenate([[[0, 0, 1.0]], ring, [[0, 0, -1.0]]]) * np.asarray(radii, float) + np.asarray(center, float)
    tris = []
    top, bot = 0, len(v) - 1
    j = np.arange(sl)
    jn = (j + 1) % sl
    tris.append(np.stack([np.full(sl, top), 1 + j, 1 + jn], 1))
    for r in range(st - 2):
        a, b = 1 + r * sl, 1 + (r + 1) * sl
        tris.append(np.stack([a + j, b + j, b + jn], 1))
        tris.append(np.stack([a + j, b + jn, a + jn], 1))
    last = 1 + (st - 2) * sl
    tris.append(np.stack([np.full(sl, bot), last + jn, last + j], 1))
    return v, np.concatenate(tris).astype(np.int64)


def rot_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation about z by ``yaw`` (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def place(vertices: np.ndarray, yaw: float = 0.0, translation: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Rotate (N, 3) vertices about z by ``yaw`` (rad) then translate (m)."""
    return np.asarray(vertices, float) @ rot_z(yaw).T + np.asarray(translation, float)


@dataclass
class Part:
    """A piece of an object in the object's local frame.

    Attributes:
        vertices: (N, 3) float64 (m).
        triangles: (M, 3) int64 indices into ``vertices``.
        role: material role name (resolved to a material by the generator, e.g. ``"fabric"``).
        material: explicit material index, overriding ``role`` when not None.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    role: str
    material: int | None = None


@dataclass
class MeshBuilder:
    """Accumulates triangles with per-triangle instance and material ids.

    Attributes:
        vertices: list of (N_i, 3) chunks.
        triangles: list of (M_i, 3) chunks (global indices).
        tri_instance: list of (M_i,) instance ids.
        tri_material: list of (M_i,) material ids.
    """

    vertices: list[np.ndarray] = field(default_factory=list)
    triangles: list[np.ndarray] = field(default_factory=list)
    tri_instance: list[np.ndarray] = field(default_factory=list)
    tri_material: list[np.ndarray] = field(default_factory=list)
    _count: int = 0

    def add(self, vertices: np.ndarray, triangles: np.ndarray, instance: int, material: int) -> None:
        """Append one mesh chunk (already in world coordinates)."""
        v = np.asarray(vertices, np.float64).reshape(-1, 3)
        t = np.asarray(triangles, np.int64).reshape(-1, 3)
        self.vertices.append(v)
        self.triangles.append(t + self._count)
        self.tri_instance.append(np.full(len(t), instance, np.int32))
        self.tri_material.append(np.full(len(t), material, np.int32))
        self._count += len(v)

    @property
    def triangle_count(self) -> int:
        return int(sum(len(t) for t in self.triangles))

    def build(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Concatenate: vertices (V, 3) float32, triangles (M, 3) int32, instance (M,) int32, material (M,) int32."""
        if not self.triangles:
            return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32), np.zeros(0, np.int32), np.zeros(0, np.int32)
        return (np.concatenate(self.vertices).astype(np.float32), np.concatenate(self.triangles).astype(np.int32),
                np.concatenate(self.tri_instance), np.concatenate(self.tri_material))
