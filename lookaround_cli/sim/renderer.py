"""Headless RGB-D renderer with per-pixel ground truth, on Open3D's ``RaycastingScene`` (Embree, CPU).

One ray per pixel through the pixel centre, OpenCV convention: pixel ``(u, v)`` looks along
``((u - cx) / fx, (v - cy) / fy, 1)`` in the optical frame. (Open3D's own
``create_rays_pinhole`` puts pixel centres at ``u + 0.5``; we build the rays ourselves.) Because
the camera-frame direction has z = 1, the hit distance in units of the direction vector *is* the
z-depth in metres.

Shading: two-sided Lambert from the ceiling lamp of the room a triangle faces (optionally with
per-pixel shadow rays), a directional "window" light and a hemispherical ambient term, on
procedural triplanar textures, in linear light, tone mapped to sRGB with a lookup table. The
lights are static, so irradiance is computed once per vertex of a render mesh whose triangles are
split to at most ``max_edge_m`` and interpolated per pixel with the hit's barycentric
coordinates (Gouraud); textures, depth and labels are per pixel. Triangle ids reported are those
of the scene, not of the split mesh.

Scenes with a :class:`~lookaround_cli.sim.styles.ViewStyle` (the ``viewdep`` family) add what makes
a surface look different from different directions: Blinn-Phong highlights from the room's lamp
and the window light on glossy materials, a mirror reflection ray per pixel of reflective
materials (screens, metal: they pick up windows and lamps), then per view an auto-exposure gain and
a grey-world white balance (a bright window in view darkens the rest), and veiling glare (light
above a threshold spills into its neighbourhood). Scenes without one render exactly as before.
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
        max_edge_m: longest triangle edge of the render mesh (m), for smooth per-vertex lighting.
    """

    shading: bool = True
    shadows: bool | None = None
    threads: int = 0
    light_grid_cell_m: float = 0.1
    max_edge_m: float = 0.75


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


def rotate_rays(dcam: np.ndarray, R: np.ndarray) -> np.ndarray:
    """World directions ``dcam @ R.T`` of (N, 3) optical-frame rays with z = 1, without BLAS.

    A BLAS matrix product here wakes OpenBLAS's worker threads, which then spin for a while and
    take the cores from the ray caster's own threads (measured: ray casting twice as slow).
    """
    Rf = np.asarray(R, np.float32)
    out = np.empty((len(dcam), 3), np.float32)
    x, y = dcam[:, 0], dcam[:, 1]
    for j in range(3):
        col = out[:, j]
        np.multiply(x, Rf[j, 0], out=col)
        col += y * Rf[j, 1]
        col += Rf[j, 2]
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) row-wise dot products of two (N, 3) arrays (no BLAS)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def split_large_triangles(vertices: np.ndarray, triangles: np.ndarray, max_edge_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Split triangles 1 -> 4 until no edge is longer than ``max_edge_m``.

    Returns:
        corners (M', 3, 3) float32 of the resulting triangles and parent (M',) int64 indices into
        ``triangles``.
    """
    tri = np.asarray(vertices, np.float64)[np.asarray(triangles, np.int64)]
    parent = np.arange(len(tri))
    out_t, out_p = [], []
    while len(tri):
        e = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2), axis=1)
        small = e <= max_edge_m
        out_t.append(tri[small])
        out_p.append(parent[small])
        tri, parent = tri[~small], parent[~small]
        if not len(tri):
            break
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tri = np.concatenate([np.stack(q, 1) for q in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
        parent = np.tile(parent, 4)
    if not out_t:
        return np.zeros((0, 3, 3), np.float32), np.zeros(0, np.int64)
    return np.concatenate(out_t).astype(np.float32), np.concatenate(out_p)


class Renderer:
    """Ray-cast renderer of one :class:`Scene`.

    Args:
        scene: the scene (its geometry is copied into Embree once).
        config: options.
    """

    def __init__(self, scene: Scene, config: RenderConfig | None = None) -> None:
        import open3d as o3d

        self._o3d = o3d
        self.scene = scene
        self.config = cfg = config or RenderConfig()
        corners, parent = split_large_triangles(scene.vertices, scene.triangles, cfg.max_edge_m)
        self._parent = np.concatenate([parent, [-1]]).astype(np.int32)  # render triangle -> scene triangle
        self.rc = o3d.t.geometry.RaycastingScene()
        if len(corners):
            self.rc.add_triangles(o3d.core.Tensor(np.ascontiguousarray(corners.reshape(-1, 3))),
                                  o3d.core.Tensor(np.arange(3 * len(corners), dtype=np.uint32).reshape(-1, 3)))
        self.render_triangles = len(corners)
        # Per render-triangle lookups, each with a trailing "no hit" row (index -1).
        cls = scene.instance_class_lut()
        inst = scene.tri_instance[parent] if len(parent) else np.zeros(0, np.int32)
        self.tri_instance = np.concatenate([inst, [0]]).astype(np.int32)
        self.tri_class = np.concatenate([cls[np.clip(inst, 0, len(cls) - 1)], [0]]).astype(np.uint8)
        self.materials = MaterialTable(scene.materials)
        mat = scene.tri_material[parent] if len(parent) else np.zeros(0, np.int32)
        self.tri_material = np.concatenate([mat, [len(scene.materials)]]).astype(np.int32)
        n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]).astype(np.float64)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        # Dominant normal axis per triangle, for triplanar texture coordinates.
        self.tri_axis = np.concatenate([np.argmax(np.abs(n), axis=1), [2]]).astype(np.int8)
        self._lut = linear_to_srgb_lut(4096)
        self._ray_cache: dict[Intrinsics, np.ndarray] = {}
        self._build_lighting(corners, n)

    # ------------------------------------------------------------------ lights
    def _lamps(self) -> list:
        sc = self.scene
        if sc.lights:
            return sc.lights
        from lookaround_cli.sim.scene import PointLight

        lo, hi = sc.bounds() if len(sc.vertices) else (np.zeros(3), np.ones(3))
        c = (lo + hi) / 2
        return [PointLight((float(c[0]), float(c[1]), float(hi[2] - 0.3)))]

    def _build_lighting(self, corners: np.ndarray, n: np.ndarray) -> None:
        """Lamp of every render triangle and the per-vertex irradiance tables."""
        sc, lit, cell = self.scene, self.scene.lighting, self.config.light_grid_cell_m
        lights = self._lamps()
        self.light_pos = np.array([li.position for li in lights], np.float64)
        lo, hi = sc.bounds() if len(sc.vertices) else (np.zeros(3), np.ones(3))
        org = lo[:2].astype(np.float64) - cell
        w = int(np.ceil((hi[0] - lo[0]) / cell)) + 3
        h = int(np.ceil((hi[1] - lo[1]) / cell)) + 3
        iy, ix = np.mgrid[0:h, 0:w]
        cx, cy = org[0] + (ix + 0.5) * cell, org[1] + (iy + 0.5) * cell
        grid = np.zeros((h, w), np.int64)
        best = np.full((h, w), np.inf)
        for k, pos in enumerate(self.light_pos):  # nearest lamp in x-y ...
            d2 = (cx - pos[0]) ** 2 + (cy - pos[1]) ** 2
            grid = np.where(d2 < best, k, grid)
            best = np.minimum(best, d2)
        for k, li in enumerate(lights):  # ... unless a lamp's room contains the cell
            if li.region is not None:
                x0, y0, x1, y1 = li.region
                grid[(cx >= x0) & (cx < x1) & (cy >= y0) & (cy < y1)] = k
        self._light_grid = grid
        m = len(corners)
        # Each triangle takes the lamp of the room it faces: looked up just off its centroid on the
        # front (outward-normal) side, so a wall face is lit by the room it belongs to.
        q = corners.mean(1)[:, :2] + 0.06 * n[:, :2] if m else np.zeros((0, 2))
        gi = np.clip(((q[:, 1] - org[1]) / cell).astype(np.int64), 0, h - 1)
        gj = np.clip(((q[:, 0] - org[0]) / cell).astype(np.int64), 0, w - 1)
        lamp = self.light_pos[grid[gi, gj]] if m else np.zeros((0, 3))
        self.tri_light_pos = np.concatenate([lamp, np.zeros((1, 3))]).astype(np.float32)
        gain = lit.exposure * 4095.0  # tone-mapping table size folded in
        amb_col = np.full(3, lit.ambient) * gain
        lamp_col = np.asarray(lit.lamp_color, float) * lit.lamp_intensity * gain
        sun_col = np.asarray(lit.sun_color, float) * lit.sun_intensity * gain
        sun = -np.asarray(lit.sun_direction, float)
        sun /= np.linalg.norm(sun) + 1e-12
        P = corners.astype(np.float64)  # (m, 3, 3)
        Lv = lamp[:, None, :] - P
        d2 = np.einsum("mkc,mkc->mk", Lv, Lv) + 1e-6
        cos = np.abs(np.einsum("mkc,mc->mk", Lv, n)) / np.sqrt(d2)  # two-sided
        lamp_term = cos / (1.0 + d2 / lit.lamp_falloff_m ** 2)  # (m, 3 vertices)
        rest = (0.85 + 0.15 * n[:, 2])[:, None] * amb_col + np.abs(n @ sun)[:, None] * sun_col  # (m, 3 colours)
        emis = self.materials.emissive[self.tri_material[:-1]]
        lamp_v = lamp_term[:, :, None] * lamp_col  # (m, 3 vertices, 3 colours)
        rest_v = np.repeat(rest[:, None, :], 3, axis=1)
        lamp_v[emis] = 0.0
        rest_v[emis] = gain * (sc.view.emissive_gain if sc.view is not None else 1.0)
        self._gain = gain
        self._lamp_col = lamp_col.astype(np.float32)
        self._sun_col = sun_col.astype(np.float32)
        self._sun_dir = sun.astype(np.float32)

        def table(vals: np.ndarray) -> np.ndarray:
            """(m + 1, 9): value at vertex 0, then the differences to vertices 1 and 2 (sentinel row 0)."""
            t = np.concatenate([vals[:, 0], vals[:, 1] - vals[:, 0], vals[:, 2] - vals[:, 0]], axis=1)
            return np.concatenate([t, np.zeros((1, 9))]).astype(np.float32)

        self._irr_all = table(lamp_v + rest_v)
        self._irr_lamp = table(lamp_v)
        self._irr_rest = table(rest_v)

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
            t: (N,) float32 hit distance (inf = miss); triangle: (N,) int64 scene triangle (-1 =
            miss); normals: (N, 3) float32 geometric normals of the hit triangles.
        """
        d = np.asarray(directions, np.float32).reshape(-1, 3)
        rays = np.empty((len(d), 6), np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = d
        out = self.rc.cast_rays(self._o3d.core.Tensor.from_numpy(rays), nthreads=self.config.threads)
        tri = np.take(self._parent, out["primitive_ids"].numpy().view(np.int32)).astype(np.int64)
        return out["t_hit"].numpy(), tri, out["primitive_normals"].numpy()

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
        origin = T[:3, 3].astype(np.float32)
        dirs = rotate_rays(self.rays_for(intr), T[:3, :3])
        rays = np.empty((len(dirs), 6), np.float32)
        rays[:, :3] = origin
        rays[:, 3:] = dirs
        out = self.rc.cast_rays(self._o3d.core.Tensor.from_numpy(rays), nthreads=self.config.threads)
        t = out["t_hit"].numpy()
        # INVALID_ID (0xFFFFFFFF) viewed as int32 is -1: it indexes the trailing "no hit" row of
        # every per-triangle table, so misses need no masking.
        rtri = out["primitive_ids"].numpy().view(np.int32)
        depth = np.where(np.isfinite(t), t, np.float32(0))
        h, w = intr.height, intr.width
        inst = np.take(self.tri_instance, rtri)
        cls = np.take(self.tri_class, rtri)
        rgb = None
        if shading if shading is not None else self.config.shading:
            use_shadows = self.scene.lighting.shadows if (shadows if shadows is not None else self.config.shadows) is None \
                else (shadows if shadows is not None else self.config.shadows)
            args = (origin, dirs, depth, rtri, out["primitive_uvs"].numpy(), out["primitive_normals"].numpy(), bool(use_shadows))
            rgb = (self._shade(*args) if self.scene.view is None else self._shade_view(*args, h, w)).reshape(h, w, 3)
        tri = np.take(self._parent, rtri)
        return RenderOutput(depth.reshape(h, w), rgb, inst.reshape(h, w), cls.reshape(h, w), tri.reshape(h, w))

    # ------------------------------------------------------------------ shading
    @staticmethod
    def _interp(table: np.ndarray, rtri: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """(N, 3) per-pixel value from a per-vertex table and barycentric (u, v)."""
        v = np.take(table, rtri, axis=0)
        out = v[:, 0:3] + v[:, 3:6] * uv[:, 0:1]
        out += v[:, 6:9] * uv[:, 1:2]
        return out

    def _shade(self, origin: np.ndarray, d: np.ndarray, t: np.ndarray, rtri: np.ndarray, uv: np.ndarray,
               nrm: np.ndarray, shadows: bool) -> np.ndarray:
        """(N, 3) uint8 colours of all pixels (misses are black: the sentinel rows are zero)."""
        rad, _, _ = self._radiance(origin, d, t, rtri, uv, nrm, shadows)
        np.clip(rad, 0, 4095, out=rad)
        return np.take(self._lut, rad.astype(np.int16))

    # ------------------------------------------------------------------ view-dependent shading
    def _radiance(self, origin: np.ndarray, d: np.ndarray, t: np.ndarray, rtri: np.ndarray, uv: np.ndarray,
                  nrm: np.ndarray, shadows: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, 3) float32 diffuse radiance (tone-map table units), hit points and material ids."""
        p = d * t[:, None]
        p += origin
        mat = np.take(self.tri_material, rtri)
        axis = np.take(self.tri_axis, rtri)
        pa = np.where(axis == 0, p[:, 1], p[:, 0])
        pb = np.where(axis == 2, p[:, 1], p[:, 2])
        rad = albedo(self.materials, mat, pa, pb, p[:, 2])
        if shadows:
            L = np.take(self.tri_light_pos, rtri, axis=0)
            L -= p
            sgn = np.where(np.einsum("ij,ij->i", nrm, d) > 0, np.float32(-2e-3), np.float32(2e-3))
            srays = np.empty((len(t), 6), np.float32)
            srays[:, :3] = p + nrm * sgn[:, None]
            srays[:, 3:] = L
            occ = self.rc.test_occlusions(self._o3d.core.Tensor.from_numpy(srays), tnear=0.0, tfar=0.995,
                                          nthreads=self.config.threads).numpy()
            irr = self._interp(self._irr_rest, rtri, uv)
            irr += self._interp(self._irr_lamp, rtri, uv) * (~occ)[:, None]
        else:
            irr = self._interp(self._irr_all, rtri, uv)
        rad *= irr
        return rad, p, mat

    def _gloss(self, rad: np.ndarray, origin: np.ndarray, d: np.ndarray, p: np.ndarray, rtri: np.ndarray,
               mat: np.ndarray, nrm: np.ndarray) -> None:
        """Add Blinn-Phong highlights and mirror reflections to ``rad`` in place (glossy pixels only)."""
        mt = self.materials
        sel = np.flatnonzero(np.take(mt.glossy, mat))
        if not len(sel):
            return
        m = mat[sel]
        ks = np.take(mt.specular, m)
        kr = np.take(mt.reflect, m)
        shin = np.take(mt.shininess, m)
        ds = np.take(d, sel, axis=0)  # np.take: several times faster than fancy row indexing
        v = ds * (np.float32(-1.0) / np.sqrt(_dot(ds, ds)))[:, None]
        n = np.take(nrm, sel, axis=0)
        n *= np.where(_dot(n, v) < 0, np.float32(-1), np.float32(1))[:, None]  # face the camera
        ps = np.take(p, sel, axis=0)
        L = np.take(self.tri_light_pos, np.take(rtri, sel), axis=0)
        L -= ps
        d2 = _dot(L, L)
        d2 += np.float32(1e-6)
        L *= (np.float32(1.0) / np.sqrt(d2))[:, None]
        falloff = np.float32(self.scene.lighting.lamp_falloff_m ** 2)
        sx, sy, sz = (np.float32(c) for c in self._sun_dir)
        # lamp: half vector L + v; sun: v + sun (a directional light)
        hl = L + v
        c_l = _dot(n, hl) / np.sqrt(np.maximum(_dot(hl, hl), np.float32(1e-12)))
        c_l[_dot(n, L) <= 0] = 0
        hs = v.copy()
        hs[:, 0] += sx
        hs[:, 1] += sy
        hs[:, 2] += sz
        c_s = _dot(n, hs) / np.sqrt(np.maximum(_dot(hs, hs), np.float32(1e-12)))
        c_s[(n[:, 0] * sx + n[:, 1] * sy + n[:, 2] * sz) <= 0] = 0
        w_l = np.exp(shin * np.log(np.maximum(c_l, np.float32(1e-6))))
        w_l *= ks / (np.float32(1.0) + d2 / falloff)
        w_s = np.exp(shin * np.log(np.maximum(c_s, np.float32(1e-6))))
        w_s *= ks
        spec = w_l[:, None] * self._lamp_col[None, :]
        spec += w_s[:, None] * self._sun_col[None, :]
        refl = np.flatnonzero(kr > 0)
        if len(refl):
            r_n, r_v = np.take(n, refl, axis=0), np.take(v, refl, axis=0)
            rd = (2 * _dot(r_n, r_v))[:, None] * r_n - r_v
            rays = np.empty((len(refl), 6), np.float32)
            rays[:, :3] = np.take(ps, refl, axis=0) + r_n * np.float32(2e-3)
            rays[:, 3:] = rd
            hit = self.rc.cast_rays(self._o3d.core.Tensor.from_numpy(rays), nthreads=self.config.threads)
            h_tri = hit["primitive_ids"].numpy().view(np.int32)
            h_mat = np.take(self.tri_material, h_tri)
            # Flat approximation of what the mirror sees: the hit surface's base colour times its
            # irradiance at the first vertex (windows and lamps: their emission).
            seen = np.take(mt.base, h_mat, axis=0) * np.take(self._irr_all, h_tri, axis=0)[:, 0:3]
            spec[refl] += seen * kr[refl, None]
        if rad.flags.c_contiguous:  # add by flat element index: faster than rad[sel] += spec
            flat = rad.reshape(-1)
            flat[((sel * 3)[:, None] + np.arange(3)).ravel()] += spec.ravel()
        else:  # pragma: no cover - _radiance returns a fresh contiguous buffer
            rad[sel] += spec

    def _expose(self, rad: np.ndarray, h: int, w: int) -> np.ndarray:
        """Per-view auto-exposure, white balance and glare; (N, 3) uint8 sRGB (``rad`` is overwritten)."""
        import cv2

        vs = self.scene.view
        assert vs is not None  # only view-dependent styles expose per view
        img = rad.reshape(h, w, 3)
        sub = img[::4, ::4].reshape(-1, 3)
        m = sub.mean(0) / np.float32(4095.0) + np.float32(1e-4)
        lum = float(0.2126 * m[0] + 0.7152 * m[1] + 0.0722 * m[2])
        gain = np.ones(3, np.float32)
        if vs.auto_exposure > 0:
            lo, hi = vs.exposure_range
            gain *= np.float32(np.clip((vs.exposure_key / lum) ** vs.auto_exposure, lo, hi))
        if vs.white_balance > 0:
            wb = (m.mean() / m) ** np.float32(vs.white_balance)
            wb /= 0.2126 * wb[0] + 0.7152 * wb[1] + 0.0722 * wb[2]
            gain *= wb.astype(np.float32)
        img *= gain  # rad is this render's own buffer
        if vs.glare_strength > 0:
            thr = np.float32(vs.glare_threshold * 4095.0)
            small = cv2.resize(img, (max(w // 4, 1), max(h // 4, 1)), interpolation=cv2.INTER_AREA)
            bright = np.maximum(small - thr, 0)
            if bright.any():
                sigma = vs.glare_sigma_px * w / 320.0 / 4.0
                halo = cv2.GaussianBlur(bright, (0, 0), sigma)
                img += cv2.resize(halo, (w, h), interpolation=cv2.INTER_LINEAR) * np.float32(vs.glare_strength)
        np.clip(img, 0, 4095, out=img)
        return np.take(self._lut, img.reshape(-1, 3).astype(np.int16))

    def _shade_view(self, origin: np.ndarray, d: np.ndarray, t: np.ndarray, rtri: np.ndarray, uv: np.ndarray,
                    nrm: np.ndarray, shadows: bool, h: int, w: int) -> np.ndarray:
        """(N, 3) uint8 colours with the scene's view-dependent appearance."""
        rad, p, mat = self._radiance(origin, d, t, rtri, uv, nrm, shadows)
        self._gloss(rad, origin, d, p, rtri, mat, nrm)
        return self._expose(rad, h, w)
