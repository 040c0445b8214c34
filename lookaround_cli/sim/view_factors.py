"""How each ground-truth object is seen in a rendered frame: distance, angle to its front, truncation, occlusion.

The recorder stores these per annotation (``annotations[].view``) so that the premise measurement
(:mod:`lookaround_cli.evaluation.view_agreement`) can break detector agreement down by viewing
condition. Definitions (all for one object in one frame):

- ``distance_m``: median noise-free z-depth (m) over the object's visible pixels.
- ``front_angle_deg``: angle (degrees, 0..180) in the world x-y plane between the object's front
  direction (:meth:`lookaround_cli.sim.scene.Instance.front`) and the direction from the object's
  centre to the camera: 0 = seen from the front, 90 = from the side, 180 = from behind. Left out
  when the scene does not know the object's orientation (imported meshes, scenes made before it
  was recorded).
- ``box_inside``: share of the area of the object's *unoccluded, untruncated* box (its projection
  on the infinite image plane, triangles clipped at ``near``) that lies inside the image
  (1 = not truncated).
- ``mask_visible``: visible pixels / pixels the object would cover inside the image if nothing
  were in front of it (1 = not occluded). The unoccluded mask is ray cast against the object alone,
  with the renderer's rays, so an unoccluded object scores exactly 1.
- ``unoccluded_px``: that unoccluded in-image area (px).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.sim.renderer import camera_rays, rotate_rays
from lookaround_cli.sim.scene import Scene

#: Near clipping plane (m) of the untruncated box: geometry closer than this cannot be in view.
NEAR_M = 0.1


def box_inside_fraction(box: np.ndarray, width: int, height: int) -> float:
    """Share of a continuous box's area inside the image.

    Args:
        box: (4,) ``u0, v0, u1, v1`` in pixel coordinates (pixel centres at integers, so the image
            spans ``[-0.5, width - 0.5] x [-0.5, height - 0.5]``).
        width, height: image size (px).

    Returns:
        The fraction in [0, 1] (1 for a degenerate box inside the image, 0 outside).
    """
    u0, v0, u1, v1 = (float(x) for x in box)
    area = max(u1 - u0, 0.0) * max(v1 - v0, 0.0)
    iu = max(min(u1, width - 0.5) - max(u0, -0.5), 0.0)
    iv = max(min(v1, height - 0.5) - max(v0, -0.5), 0.0)
    if area <= 0:
        return 1.0 if (iu > 0 or iv > 0 or (-0.5 <= u0 <= width - 0.5 and -0.5 <= v0 <= height - 0.5)) else 0.0
    return float(min(iu * iv / area, 1.0))


def projected_box(corners_cam: np.ndarray, intr: Intrinsics, near: float = NEAR_M) -> np.ndarray | None:
    """Box of triangles' projection on the infinite image plane, clipped at the plane ``z = near``.

    Args:
        corners_cam: (M, 3, 3) triangle corners in the optical camera frame (m).
        intr: intrinsics.
        near: clipping depth (m).

    Returns:
        (4,) ``u0, v0, u1, v1`` (px, continuous), or None when nothing lies beyond ``near``.
    """
    c = np.asarray(corners_cam, np.float64)
    pts = [c.reshape(-1, 3)[c.reshape(-1, 3)[:, 2] >= near]]
    for a, b in ((0, 1), (1, 2), (2, 0)):
        pa, pb = c[:, a], c[:, b]
        za, zb = pa[:, 2], pb[:, 2]
        cross = (za - near) * (zb - near) < 0
        if cross.any():
            t = (near - za[cross]) / (zb[cross] - za[cross])
            pts.append(pa[cross] + t[:, None] * (pb[cross] - pa[cross]))
    p = np.concatenate(pts)
    if not len(p):
        return None
    u = intr.fx * p[:, 0] / p[:, 2] + intr.cx
    v = intr.fy * p[:, 1] / p[:, 2] + intr.cy
    return np.array([u.min(), v.min(), u.max(), v.max()])


class ViewFactorProbe:
    """Computes the per-object view factors of rendered frames of one scene.

    Args:
        scene: the scene (its instances' ``yaw`` gives the front direction when known).
        threads: ray-casting threads (0 = all cores).
    """

    def __init__(self, scene: Scene, threads: int = 0) -> None:
        self.scene = scene
        self.threads = int(threads)
        self._corners: dict[int, np.ndarray] = {}
        self._centre: dict[int, np.ndarray] = {}
        self._rc: dict[int, Any] = {}
        self._rays: dict[Intrinsics, np.ndarray] = {}

    def _object(self, iid: int) -> np.ndarray:
        c = self._corners.get(iid)
        if c is None:
            sel = np.flatnonzero(self.scene.tri_instance == iid)
            c = np.asarray(self.scene.vertices, np.float64)[np.asarray(self.scene.triangles, np.int64)[sel]]
            self._corners[iid] = c
            flat = c.reshape(-1, 3)
            self._centre[iid] = (flat.min(0) + flat.max(0)) / 2 if len(flat) else np.zeros(3)
        return c

    def _scene_of(self, iid: int) -> Any:
        rc = self._rc.get(iid)
        if rc is None:
            import open3d as o3d

            c = self._object(iid).astype(np.float32)
            rc = o3d.t.geometry.RaycastingScene()
            if len(c):
                rc.add_triangles(o3d.core.Tensor.from_numpy(np.ascontiguousarray(c.reshape(-1, 3))),
                                 o3d.core.Tensor.from_numpy(np.arange(3 * len(c), dtype=np.uint32).reshape(-1, 3)))
            self._rc[iid] = rc
        return rc

    def front_angle_deg(self, iid: int, camera_xy: np.ndarray) -> float | None:
        """Angle (deg, 0..180) between object ``iid``'s front and the direction to ``camera_xy`` (world m); None if unknown."""
        inst = self.scene.instances.get(iid)
        front = inst.front() if inst is not None and hasattr(inst, "front") else None
        if front is None:
            return None
        self._object(iid)
        d = np.asarray(camera_xy, np.float64)[:2] - self._centre[iid][:2]
        n = float(np.hypot(d[0], d[1]))
        if n < 1e-9:
            return None
        cosang = float(np.clip(np.dot(d / n, np.asarray(front, np.float64)), -1.0, 1.0))
        return math.degrees(math.acos(cosang))

    def factors(self, instance_map: np.ndarray, depth_clean: np.ndarray, T_world_cam: np.ndarray, intr: Intrinsics,
                ids: list[int] | None = None) -> dict[int, dict[str, float]]:
        """View factors of the objects visible in one frame.

        Args:
            instance_map: (H, W) int instance ids of the rendered frame (0 = none).
            depth_clean: (H, W) float32 noise-free z-depth (m).
            T_world_cam: (4, 4) camera-to-world pose (OpenCV optical frame).
            intr: the frame's intrinsics.
            ids: instance ids to describe (default: every id in the image).

        Returns:
            instance id -> ``{"distance_m", "box_inside", "mask_visible", "unoccluded_px"[, "front_angle_deg"]}``.
        """
        T = np.asarray(T_world_cam, np.float64)
        R, t = T[:3, :3], T[:3, 3]
        h, w = instance_map.shape
        if ids is None:
            ids = [int(i) for i in np.unique(instance_map) if i > 0]
        rays = self._rays.get(intr)
        if rays is None:
            rays = self._rays[intr] = camera_rays(intr)
        out: dict[int, dict[str, float]] = {}
        for iid in ids:
            vis = instance_map == iid
            nvis = int(vis.sum())
            corners = self._object(iid)
            if nvis == 0 or not len(corners):
                continue
            cam = (corners.reshape(-1, 3) - t) @ R  # world -> camera: R^T (p - t)
            box = projected_box(cam.reshape(-1, 3, 3), intr)
            d: dict[str, float] = {"distance_m": round(float(np.median(depth_clean[vis])), 4)}
            if box is None:  # cannot happen for a visible object; kept safe
                box = np.array([0.0, 0.0, w - 1.0, h - 1.0])
            d["box_inside"] = round(box_inside_fraction(box, w, h), 4)
            # The unoccluded mask, cast only inside the in-image part of the box.
            u0, v0 = max(int(math.floor(box[0])), 0), max(int(math.floor(box[1])), 0)
            u1, v1 = min(int(math.ceil(box[2])), w - 1), min(int(math.ceil(box[3])), h - 1)
            full = np.zeros((h, w), bool)
            if u1 >= u0 and v1 >= v0:
                pix = (np.arange(v0, v1 + 1)[:, None] * w + np.arange(u0, u1 + 1)[None, :]).reshape(-1)
                dirs = rotate_rays(rays[pix], R)
                rr = np.empty((len(dirs), 6), np.float32)
                rr[:, :3] = t.astype(np.float32)
                rr[:, 3:] = dirs
                import open3d as o3d

                hit = np.isfinite(self._scene_of(iid).cast_rays(o3d.core.Tensor.from_numpy(rr), nthreads=self.threads)["t_hit"].numpy())
                full.reshape(-1)[pix[hit]] = True
            # Edge pixels can differ by a hair between the two ray casters: the visible mask counts as unoccluded.
            full |= vis
            nfull = int(full.sum())
            d["mask_visible"] = round(nvis / nfull, 4)
            d["unoccluded_px"] = nfull
            ang = self.front_angle_deg(iid, t[:2])
            if ang is not None:
                d["front_angle_deg"] = round(ang, 2)
            out[iid] = d
        return out

    def annotate(self, annotations: list[dict], instance_map: np.ndarray, depth_clean: np.ndarray, T_world_cam: np.ndarray,
                 intr: Intrinsics) -> list[dict]:
        """Add ``view`` (the factors) to ground-truth annotations of one frame (in place; returns them).

        Args:
            annotations: COCO annotations with ``instance_id`` (as :func:`annotations_from_instances` makes).
            instance_map, depth_clean, T_world_cam, intr: the frame, as in :meth:`factors`.
        """
        ids = [int(a["instance_id"]) for a in annotations if "instance_id" in a]
        if not ids:
            return annotations
        f = self.factors(instance_map, depth_clean, T_world_cam, intr, ids)
        for a in annotations:
            v = f.get(int(a.get("instance_id", -1)))
            if v is not None:
                a["view"] = v
        return annotations
