"""Headless RGB-D renderer with per-pixel ground truth, on Open3D's ``RaycastingScene`` (Embree, CPU).

One ray per pixel through the pixel centre, OpenCV convention: pixel ``(u, v)`` looks along
``((u - cx) / fx, (v - cy) / fy, 1)`` in the optical frame. (Open3D's own
``create_rays_pinhole`` puts pixel centres at ``u + 0.5``; we build the rays ourselves.) Because
the camera-frame direction has z = 1, the hit distance in units of the direction vector *is* the
z-depth in metres.

Shading: Lambert from the ceiling lamp of the room a triangle faces (optionally shadowed) plus a
directional "window" light and a hemispherical ambient term, on procedural triplanar textures, in
linear light, tone mapped to sRGB with a lookup table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.sim.materials import MaterialTable, albedo, linear_to_srgb_lut
from lookaround_cli.sim.scene import Scene


@dataclass
class RenderConfig:
    """Renderer options.

    Attributes:
        shading: compute the colour image (off: depth and labels only).
        shadows: shadow rays towards the lamps; None uses the scene's lighting setting.
        threads: ray-casting threads, 0 = all cores.
        light_grid_cell_m: cell of the lookup grid that assigns each triangle to a lamp (m).
    """

    shading: bool = True
    shadows: bool | None = None
    threads: int = 0
    light_grid_cell_m: float = 0.1


@dataclass
class RenderOutput:
    """One rendered view.

    Attributes:
        depth: (H, W) float32 z-depth (m) in the optical frame; 0 where no surface was hit.
        rgb: (H, W, 3) uint8 RGB, or None when shading was off.
        instance: (H, W) int32 instance id (0 = nothing or unlabelled).
        class_id: (H, W) uint8 task class id (0 = background).
        triangle: (H, W) int32 hit triangle index (-1 = none).
    """

    depth: np.ndarray
    rgb: np.ndarray | None
    instance: np.ndarray
    class_id: np.ndarray
    triangle: np.ndarray


def camera_rays(intr: Intrinsics) -> np.ndarray:
    """(H * W, 3) float32 optical-frame ray directions with z = 1, row-major pixel order."""
    u = (np.arange(intr.width, dtype=np.float64) - intr.cx) / intr.fx
    v = (np.arange(intr.height, dtype=np.float64) - intr.cy) / intr.fy
    d = np.empty((intr.height, intr.width, 3), np.float32)
    d[:, :, 0] = u[None, :]
    d[:, :, 1] = v[:, None]
    d[:, :, 2] = 1.0
    return d.reshape(-1, 3)


class Renderer:
    """Ray-cast renderer of one :class:`Scene`.

    Args:
        scene: the scene (its arrays are copied into Embree once).
        config: options.
    """

    def __init__(self, scene: Scene, config: RenderConfig | None = None) -> None:
        import open3d as o3d

        self._o3d = o3d
        self.scene = scene
        self.config = config or RenderConfig()
        self.rc = o3d.t.geometry.RaycastingScene()
        if len(scene.triangles):
            self.rc.add_triangles(o3d.core.Tensor(np.ascontiguousarray(scene.vertices, np.float32)),
                                  o3d.core.Tensor(np.ascontiguousarray(scene.triangles, np.uint32)))
        m = len(scene.triangles)
        self._sentinel = m
        # Per-triangle lookups with a trailing "no hit" row.
        self.tri_instance = np.concatenate([scene.tri_instance.astype(np.int32), np.zeros(1, np.int32)])
        cls = scene.instance_class_lut()
        inst_clip = np.clip(scene.tri_instance, 0, len(cls) - 1)
        self.tri_class = np.concatenate([cls[inst_clip], [0]]).astype(np.uint8)
        self.materials = MaterialTable(scene.materials)
        self.tri_material = np.concatenate([scene.tri_material.astype(np.int32), np.array([len(scene.materials)], np.int32)])
        # Dominant normal axis per triangle, for triplanar texture coordinates.
        if m:
            tv = scene.vertices[scene.triangles].astype(np.float64)
            fn = np.abs(np.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0]))
            axis = np.argmax(fn, axis=1).astype(np.int8)
        else:
            axis = np.zeros(0, np.int8)
        self.tri_axis = np.concatenate([axis, [2]]).astype(np.int8)
        lit = scene.lighting
        sun = -np.asarray(lit.sun_direction, np.float32)
        self._sun_dir = (sun / (np.linalg.norm(sun) + 1e-9)).astype(np.float32)
        # Rows: ambient, lamp and sun colours, pre-multiplied by their levels and by exposure and
        # the tone-mapping table size, so shading ends in one matrix product.
        gain = lit.exposure * 4095.0
        self._light_colors = (np.stack([np.full(3, lit.ambient), np.asarray(lit.lamp_color, float) * lit.lamp_intensity,
                                        np.asarray(lit.sun_color, float) * lit.sun_intensity]) * gain).astype(np.float32)
        self._emissive_irr = np.float32(gain)
        self._inv_f2 = np.float32(1.0 / lit.lamp_falloff_m ** 2)
        self._lut = linear_to_srgb_lut(4096)
        self._ray_cache: dict[Intrinsics, np.ndarray] = {}
        self._build_light_grid()

    # ------------------------------------------------------------------ lights
    def _build_light_grid(self) -> None:
        sc = self.scene
        lo, hi = (sc.bounds() if len(sc.vertices) else (np.zeros(3), np.ones(3)))
        lights = sc.lights
        if not lights:  # a lamp above the middle of the scene
            c = (lo + hi) / 2
            from lookaround_cli.sim.scene import PointLight
            lights = [PointLight((float(c[0]), float(c[1]), float(hi[2] - 0.3)))]
        self.light_pos = np.array([li.position for li in lights], np.float32)
        cell = self.config.light_grid_cell_m
        self._lg_origin = lo[:2].astype(np.float64) - cell
        w = int(np.ceil((hi[0] - lo[0]) / cell)) + 3
        h = int(np.ceil((hi[1] - lo[1]) / cell)) + 3
        iy, ix = np.mgrid[0:h, 0:w]
        cx = self._lg_origin[0] + (ix + 0.5) * cell
        cy = self._lg_origin[1] + (iy + 0.5) * cell
        d2 = (cx[..., None] - self.light_pos[:, 0]) ** 2 + (cy[..., None] - self.light_pos[:, 1]) ** 2
        grid = np.argmin(d2, axis=-1).astype(np.int32)
        for k, li in enumerate(lights):
            if li.region is not None:
                x0, y0, x1, y1 = li.region
                grid[(cx >= x0) & (cx < x1) & (cy >= y0) & (cy < y1)] = k
        self._light_grid = grid
        # Lamp per triangle: the region/nearest lamp of a point just off the triangle's centroid on
        # its front side (outward normal), so wall faces take the lamp of the room they face.
        sc_ = self.scene
        if len(sc_.triangles):
            tv = sc_.vertices[sc_.triangles].astype(np.float64)
            cen = tv.mean(1)
            nrm = np.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
            nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
            q = cen[:, :2] + 0.06 * nrm[:, :2]
            gi = np.clip(((q[:, 1] - self._lg_origin[1]) / cell).astype(np.int64), 0, h - 1)
            gj = np.clip(((q[:, 0] - self._lg_origin[0]) / cell).astype(np.int64), 0, w - 1)
            tri_light = grid[gi, gj]
        else:
            tri_light = np.zeros(0, np.int64)
        self.tri_light_pos = np.concatenate([self.light_pos[tri_light], np.zeros((1, 3), np.float32)]).astype(np.float32)
        self._lg_cell = cell

    # ------------------------------------------------------------------ rays
    def rays_for(self, intr: Intrinsics) -> np.ndarray:
        """Cached (H * W, 3) optical-frame ray directions for ``intr``."""
        r = self._ray_cache.get(intr)
        if r is None:
            r = camera_rays(intr)
            if len(self._ray_cache) > 8:
                self._ray_cache.clear()
            self._ray_cache[intr] = r
        return r

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cast arbitrary rays.

        Args:
            origins: (N, 3) or (3,) float world origins (m).
            directions: (N, 3) float world directions (hit distances are in their length units).

        Returns:
            t: (N,) float32 hit distance (inf = miss); triangle: (N,) int64 (-1 = miss);
            normals: (N, 3) float32 geometric normals of the hit triangles.
        """
        d = np.asarray(directions, np.float32).reshape(-1, 3)
        rays = np.empty((len(d), 6), np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = d
        out = self.rc.cast_rays(self._o3d.core.Tensor.from_numpy(rays), nthreads=self.config.threads)
        return out["t_hit"].numpy(), out["primitive_ids"].numpy().view(np.int32).astype(np.int64), out["primitive_normals"].numpy()

    def render(self, T_world_cam: np.ndarray, intr: Intrinsics, shading: bool | None = None,
               shadows: bool | None = None) -> RenderOutput:
        """Render a view.

        Args:
            T_world_cam: (4, 4) camera-to-world pose, OpenCV optical camera frame.
            intr: pinhole intrinsics (pixel-centre convention).
            shading: override :attr:`RenderConfig.shading`.
            shadows: override the shadow setting.

        Returns:
            The depth, colour and label images.
        """
        T = np.asarray(T_world_cam, np.float64)
        R = T[:3, :3].astype(np.float32)
        origin = T[:3, 3].astype(np.float32)
        dcam = self.rays_for(intr)
        n = len(dcam)
        dirs = dcam @ R.T
        rays = np.empty((n, 6), np.float32)
        rays[:, :3] = origin
        rays[:, 3:] = dirs
        out = self.rc.cast_rays(self._o3d.core.Tensor.from_numpy(rays), nthreads=self.config.threads)
        t = out["t_hit"].numpy()
        # INVALID_ID (0xFFFFFFFF) viewed as int32 is -1: it indexes the trailing "no hit" row of
        # every per-triangle table, so misses need no masking.
        tri = out["primitive_ids"].numpy().view(np.int32)
        depth = np.where(np.isfinite(t), t, np.float32(0))
        h, w = intr.height, intr.width
        inst = np.take(self.tri_instance, tri)
        cls = np.take(self.tri_class, tri)
        rgb = None
        if shading if shading is not None else self.config.shading:
            rgb = self._shade(origin, dirs, depth, tri, out["primitive_normals"].numpy(),
                              self.config.shadows if shadows is None else shadows).reshape(h, w, 3)
        return RenderOutput(depth.reshape(h, w), rgb, inst.reshape(h, w), cls.reshape(h, w), tri.reshape(h, w))

    # ------------------------------------------------------------------ shading
    def _shade(self, origin: np.ndarray, d: np.ndarray, t: np.ndarray, tri: np.ndarray,
               nrm: np.ndarray, shadows: bool | None) -> np.ndarray:
        """(N, 3) uint8 colours of all pixels (misses are black: the sentinel material is black)."""
        lit = self.scene.lighting
        if shadows is None:
            shadows = lit.shadows
        p = d * t[:, None]
        p += origin
        # Geometric normals come in either winding: sgn makes every cosine camera-facing.
        sgn = np.where(np.einsum("ij,ij->i", nrm, d) > 0, np.float32(-1), np.float32(1))
        mat = np.take(self.tri_material, tri)
        axis = np.take(self.tri_axis, tri)
        pa = np.where(axis == 0, p[:, 1], p[:, 0])
        pb = np.where(axis == 2, p[:, 1], p[:, 2])
        alb = albedo(self.materials, mat, pa, pb, p[:, 2])
        # Each triangle takes its light from the lamp of the room it faces (precomputed).
        L = np.take(self.tri_light_pos, tri, axis=0)
        L -= p
        dist2 = np.einsum("ij,ij->i", L, L)
        dist2 += np.float32(1e-6)
        S = np.empty((len(t), 3), np.float32)
        # Lambert with a smooth fall-off: I * cos / (1 + d^2 / f^2).
        lamp = np.einsum("ij,ij->i", nrm, L)
        lamp *= sgn
        np.maximum(lamp, 0, out=lamp)
        lamp /= np.sqrt(dist2) * (np.float32(1.0) + dist2 * self._inv_f2)
        if shadows:
            srays = np.empty((len(t), 6), np.float32)
            srays[:, :3] = p + nrm * (sgn * np.float32(2e-3))[:, None]
            srays[:, 3:] = L
            occ = self.rc.test_occlusions(self._o3d.core.Tensor.from_numpy(srays), tnear=0.0, tfar=0.995,
                                          nthreads=self.config.threads).numpy()
            lamp[occ] = 0
        S[:, 1] = lamp
        sun = nrm @ self._sun_dir
        sun *= sgn
        S[:, 2] = np.maximum(sun, 0)
        S[:, 0] = np.float32(0.85) + np.float32(0.15) * sgn * nrm[:, 2]
        irr = S @ self._light_colors
        emis = np.take(self.materials.emissive, mat)
        if emis.any():
            irr[emis] = self._emissive_irr
        alb *= irr
        np.clip(alb, 0, 4095, out=alb)
        return np.take(self._lut, alb.astype(np.int16))
