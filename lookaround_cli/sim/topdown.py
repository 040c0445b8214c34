"""Top-down pictures of a scene (orthographic, ceiling removed), optionally with a trajectory.

Pictures are (H, W, 3) uint8 RGB with north (+y) up: pixel row 0 is the largest y.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lookaround_cli.sim.scene import Scene

#: Display colours of the task classes 1..6 (RGB), index 0 unused.
CLASS_COLORS = np.array([[0, 0, 0], [220, 50, 50], [40, 170, 60], [60, 90, 220], [0, 190, 200], [200, 60, 200], [240, 150, 20]], np.uint8)
_HIDDEN = {"ceiling", "ceiling lamp"}


@dataclass
class TopDownView:
    """A picture and its pixel mapping.

    Attributes:
        image: (H, W, 3) uint8 RGB.
        origin: world (x, y) of the picture's lower-left corner (m).
        px_per_m: resolution.
    """

    image: np.ndarray
    origin: np.ndarray
    px_per_m: float

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) int pixel (col, row) of (N, 2) world points."""
        xy = np.atleast_2d(np.asarray(xy, float))
        col = (xy[:, 0] - self.origin[0]) * self.px_per_m
        row = self.image.shape[0] - 1 - (xy[:, 1] - self.origin[1]) * self.px_per_m
        return np.stack([col, row], 1).round().astype(np.int32)


def _class_colors(n: int) -> np.ndarray:
    if n + 1 <= len(CLASS_COLORS):
        return CLASS_COLORS
    extra = (np.random.default_rng(0).integers(40, 230, (n + 1 - len(CLASS_COLORS), 3))).astype(np.uint8)
    return np.concatenate([CLASS_COLORS, extra])


def render_topdown(scene: Scene, px_per_m: float = 40.0, show_nav: bool = True, labels: bool = True,
                   margin_m: float = 0.3) -> TopDownView:
    """Render the scene from above.

    Args:
        scene: the scene.
        px_per_m: resolution (pixels per metre).
        show_nav: tint the navigable floor (for a 0.18 m agent) green.
        labels: outline task-class objects in their class colour and name them.
        margin_m: border around the geometry (m).

    Returns:
        The picture.
    """
    import open3d as o3d

    hidden = {i for i, inst in scene.instances.items() if inst.category in _HIDDEN}
    keep = ~np.isin(scene.tri_instance, list(hidden)) if hidden else np.ones(len(scene.triangles), bool)
    tri = scene.triangles[keep]
    tri_inst = scene.tri_instance[keep]
    tri_mat = scene.tri_material[keep]
    rc = o3d.t.geometry.RaycastingScene()
    rc.add_triangles(o3d.core.Tensor(scene.vertices.astype(np.float32)), o3d.core.Tensor(tri.astype(np.uint32)))
    lo, hi = scene.bounds()
    org = lo[:2] - margin_m
    w = int(np.ceil((hi[0] - lo[0] + 2 * margin_m) * px_per_m))
    h = int(np.ceil((hi[1] - lo[1] + 2 * margin_m) * px_per_m))
    rows, cols = np.mgrid[0:h, 0:w]
    x = org[0] + (cols + 0.5) / px_per_m
    y = org[1] + (h - 1 - rows + 0.5) / px_per_m
    rays = np.zeros((h * w, 6), np.float32)
    rays[:, 0], rays[:, 1], rays[:, 2], rays[:, 5] = x.ravel(), y.ravel(), hi[2] + 1.0, -1.0
    out = rc.cast_rays(o3d.core.Tensor(rays))
    prim = out["primitive_ids"].numpy().astype(np.int64)
    hit = prim < len(tri)
    prim[~hit] = 0
    zhit = hi[2] + 1.0 - out["t_hit"].numpy()
    nz = np.abs(out["primitive_normals"].numpy()[:, 2])
    mat_rgb = np.array([m.rgb for m in scene.materials], np.float32) * 255
    col = mat_rgb[tri_mat[prim]]
    inst = tri_inst[prim]
    cats = np.array([scene.instances[i].category if i in scene.instances else "" for i in range(int(inst.max(initial=0)) + 1)], object)
    is_wall = np.isin(cats[inst], ["wall", "window"])
    shade = 0.55 + 0.45 * np.clip(zhit / max(hi[2], 1e-3), 0, 1)
    col = col * (0.5 + 0.5 * nz)[:, None] * shade[:, None]
    col[is_wall] = (60, 60, 65)
    col[~hit] = (255, 255, 255)
    img = np.clip(col, 0, 255).astype(np.uint8).reshape(h, w, 3)
    view = TopDownView(img, org.astype(np.float64), float(px_per_m))
    if show_nav and scene.nav is not None:
        free = scene.nav.free_mask(0.18)
        iy, ix = scene.nav.world_to_cell(np.stack([x.ravel(), y.ravel()], 1))
        gh, gw = free.shape
        ok = (iy >= 0) & (iy < gh) & (ix >= 0) & (ix < gw)
        m: np.ndarray = np.zeros(h * w, bool)
        m[ok] = free[iy[ok], ix[ok]]
        m = m.reshape(h, w)
        img[m] = (0.65 * img[m] + 0.35 * np.array([120, 255, 120])).astype(np.uint8)
    if labels:
        inst_img = inst.reshape(h, w) * hit.reshape(h, w)
        colors = _class_colors(len(scene.classes))
        for ins in scene.task_instances():
            mask = (inst_img == ins.id).astype(np.uint8)
            if not mask.any():
                continue
            c = tuple(int(v) for v in colors[ins.class_id])
            img[mask > 0] = (0.5 * img[mask > 0] + 0.5 * np.array(c)).astype(np.uint8)
            contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(img, contours, -1, c, 1)
        for ins in scene.task_instances():
            mask = inst_img == ins.id
            if not mask.any():
                continue
            r, cc = np.nonzero(mask)
            name = scene.classes[ins.class_id - 1]
            (tw, th), _ = cv2.getTextSize(name, cv2.FONT_HERSHEY_SIMPLEX, 0.35, 1)
            org_px = (int(np.clip(cc.mean() - tw / 2, 1, w - tw - 1)), int(np.clip(r.mean() + th / 2, th + 1, h - 2)))
            cv2.putText(img, name, org_px, cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 2, cv2.LINE_AA)
            cv2.putText(img, name, org_px, cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1, cv2.LINE_AA)
    return view


def draw_trajectory(view: TopDownView, xy: np.ndarray, yaw: np.ndarray | None = None, color=(255, 140, 0),
                    goals: np.ndarray | None = None) -> np.ndarray:
    """A copy of the picture with a path (N, 2) (m), optional headings (N,) (rad) and goal points."""
    img = view.image.copy()
    px = view.to_px(xy)
    if len(px) > 1:
        cv2.polylines(img, [px.reshape(-1, 1, 2)], False, color, 2, cv2.LINE_AA)
    if len(px):
        cv2.circle(img, tuple(int(v) for v in px[0]), 5, (0, 120, 255), -1)
        cv2.circle(img, tuple(int(v) for v in px[-1]), 5, (255, 0, 0), -1)
        if yaw is not None:
            end = np.asarray(xy)[-1] + 0.4 * np.array([np.cos(yaw[-1]), np.sin(yaw[-1])])
            cv2.arrowedLine(img, tuple(int(v) for v in px[-1]), tuple(int(v) for v in view.to_px(end)[0]), (255, 0, 0), 2)
    if goals is not None:
        for g in view.to_px(goals):
            cv2.drawMarker(img, (int(g[0]), int(g[1])), (200, 0, 200), cv2.MARKER_CROSS, 10, 2)
    return img
