"""Photo-like views: how people photograph furniture for the internet, as the detector's training data.

The paper's off-the-shelf detector learnt from COCO: photos taken by people, who stand at eye
height, frame one object from its front or a three-quarter side, at a distance where it fills a
good part of the picture, and rarely leave it cut off by the image border or hidden behind
something. A robot later sees the same objects from its own low camera, from any side, too close,
too far, truncated and occluded. :func:`sample_photo_views` draws views with that photographer's
bias and checks every constraint with the renderer's own masks:

- subject: a task-class object with a known front (``Instance.yaw``), classes drawn uniformly;
- position: a standing photographer (free floor of ``clearance_m`` radius under the camera) at eye
  height, within ``max_front_angle_deg`` of the object's front direction (front or three-quarter);
- distance: such that the object's box fills ``fill`` of the image (the larger of its width and
  height fractions), checked on the rendered silhouette;
- untruncated: every vertex of the object projects inside the image, ``margin_px`` from the border;
- unoccluded: at least ``min_visible`` of the object's silhouette (ray cast against the object
  alone) is visible in the full render.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lookaround_cli import __version__
from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io.atomic import write_json_atomic
from lookaround_cli.io.coco import annotations_from_instances, make_coco, make_image
from lookaround_cli.io.dataset import DatasetWriter
from lookaround_cli.sim.renderer import Renderer
from lookaround_cli.sim.scene import Scene
from lookaround_cli.sim.simulator import Observation, SimConfig, Simulator

Progress = Callable[[int, int], None]


@dataclass
class PhotoViewConfig:
    """The photographer's habits.

    Attributes:
        eye_height_m: camera height range above the floor (m): a standing adult.
        hfov_deg: horizontal field of view (degrees): a phone's main camera.
        max_front_angle_deg: largest angle between the object's front and the direction to the
            camera, in the floor plane (degrees): 0 = straight on, 45 = three-quarter view.
        fill: range of the larger of the object box's width and height fractions of the image.
        min_visible: smallest visible fraction of the object's silhouette (unoccluded).
        margin_px: the object's projection keeps this far from the image border (untruncated).
        aim_jitter: the camera aims at the object's centre plus a random offset of up to this
            fraction of the object's radius (photos are not all centred).
        roll_deg: standard deviation of the camera roll (degrees).
        clearance_m: free floor radius the photographer needs (m).
        tries: candidate views per accepted view before another object is drawn.
        object_tries: objects drawn per view before giving up.
    """

    eye_height_m: tuple[float, float] = (1.45, 1.75)
    hfov_deg: float = 65.0
    max_front_angle_deg: float = 50.0
    fill: tuple[float, float] = (0.25, 0.95)
    min_visible: float = 0.85
    margin_px: int = 3
    aim_jitter: float = 0.25
    roll_deg: float = 2.0
    clearance_m: float = 0.25
    tries: int = 40
    object_tries: int = 60

    def validate(self) -> "PhotoViewConfig":
        """Check the ranges.

        Raises:
            InputError: naming the bad key.
        """
        lo, hi = self.eye_height_m
        if not 0.1 <= lo <= hi:
            raise InputError(f"eye_height_m {self.eye_height_m} must be an increasing range above 0.1 m")
        if not 0 < self.fill[0] <= self.fill[1] <= 1:
            raise InputError(f"fill {self.fill} must be an increasing range in (0, 1]")
        if not 0 <= self.max_front_angle_deg <= 180:
            raise InputError(f"max_front_angle_deg {self.max_front_angle_deg} must be in 0..180")
        if not 0 < self.min_visible <= 1:
            raise InputError(f"min_visible {self.min_visible} must be in (0, 1]")
        if not 1 <= self.hfov_deg < 179:
            raise InputError(f"hfov_deg {self.hfov_deg} must be in 1..179")
        return self


@dataclass
class PhotoView:
    """One accepted view and the facts its constraints were checked on.

    Attributes:
        T_world_cam: (4, 4) optical-frame camera-to-world pose.
        instance_id: the photographed object.
        category: its category.
        distance_m: camera to the object's centre (m).
        front_angle_deg: angle between the object's front and the direction to the camera in the
            floor plane (degrees).
        eye_height_m: camera height above the floor (m).
        visible_fraction: visible share of the object's silhouette.
        fill: larger of the silhouette box's width and height fractions of the image.
        box: (x0, y0, x1, y1) silhouette box (px, inclusive pixel indices).
    """

    T_world_cam: np.ndarray
    instance_id: int
    category: str
    distance_m: float
    front_angle_deg: float
    eye_height_m: float
    visible_fraction: float
    fill: float
    box: tuple[int, int, int, int]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["T_world_cam"] = [float(v) for v in np.asarray(self.T_world_cam).reshape(-1)]
        return d


def look_at(eye: np.ndarray, target: np.ndarray, roll_rad: float = 0.0) -> np.ndarray:
    """(4, 4) optical-frame ``T_world_cam`` at ``eye`` looking at ``target`` (world z up, no roll).

    Args:
        eye: (3,) camera centre (m).
        target: (3,) point the optical axis passes through (m).
        roll_rad: rotation about the optical axis (rad).
    """
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-6:  # looking straight down or up
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    if roll_rad:
        c, s = math.cos(roll_rad), math.sin(roll_rad)
        x, y = c * x + s * y, -s * x + c * y
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


class ObjectSilhouette:
    """Ray casts against one object alone: its full, unoccluded silhouette in any view.

    Args:
        scene: the scene.
        renderer: the scene's renderer (its rays and thread setting are reused).
    """

    def __init__(self, scene: Scene, renderer: Renderer) -> None:
        import open3d as o3d

        self._o3d, self.scene, self.renderer = o3d, scene, renderer
        self._cache: dict[int, tuple[Any, np.ndarray]] = {}

    def _object(self, iid: int) -> tuple[Any, np.ndarray]:
        hit = self._cache.get(iid)
        if hit is None:
            tri = self.scene.triangles[self.scene.tri_instance == iid]
            if not len(tri):
                raise InputError(f"instance {iid} has no triangles in the scene")
            corners = np.ascontiguousarray(self.scene.vertices[tri].reshape(-1, 3), np.float32)
            rc = self._o3d.t.geometry.RaycastingScene()
            rc.add_triangles(self._o3d.core.Tensor(corners), self._o3d.core.Tensor(np.arange(len(corners), dtype=np.uint32).reshape(-1, 3)))
            hit = (rc, corners)
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[iid] = hit
        return hit

    def vertices(self, iid: int) -> np.ndarray:
        """(N, 3) float32 world vertices of the object's triangles (m)."""
        return self._object(iid)[1]

    def mask(self, iid: int, T_world_cam: np.ndarray, intr: Intrinsics) -> np.ndarray:
        """(H, W) bool: pixels whose ray hits the object when nothing else is in the way."""
        from lookaround_cli.sim.renderer import rotate_rays

        rc, _ = self._object(iid)
        T = np.asarray(T_world_cam, float)
        dirs = rotate_rays(self.renderer.rays_for(intr), T[:3, :3])
        rays = np.empty((len(dirs), 6), np.float32)
        rays[:, :3] = T[:3, 3]
        rays[:, 3:] = dirs
        t = rc.cast_rays(self._o3d.core.Tensor.from_numpy(rays), nthreads=self.renderer.config.threads)["t_hit"].numpy()
        return np.isfinite(t).reshape(intr.height, intr.width)


def project_inside(vertices: np.ndarray, T_world_cam: np.ndarray, intr: Intrinsics, margin_px: float) -> bool:
    """Do all (N, 3) world points lie in front of the camera and ``margin_px`` inside the image?"""
    T = np.asarray(T_world_cam, float)
    pc = (np.asarray(vertices, float) - T[:3, 3]) @ T[:3, :3]
    if np.any(pc[:, 2] <= 0.05):
        return False
    u = intr.fx * pc[:, 0] / pc[:, 2] + intr.cx
    v = intr.fy * pc[:, 1] / pc[:, 2] + intr.cy
    m = margin_px
    return bool(u.min() >= m - 0.5 and v.min() >= m - 0.5 and u.max() <= intr.width - 0.5 - m and v.max() <= intr.height - 0.5 - m)


def front_angle_deg(scene: Scene, iid: int, cam_xy: np.ndarray, centre_xy: np.ndarray) -> float:
    """Angle (degrees, 0..180) between an object's front and the floor-plane direction to a camera."""
    f = scene.instances[iid].front()
    if f is None:
        return float("nan")
    d = np.asarray(cam_xy, float) - np.asarray(centre_xy, float)
    n = np.linalg.norm(d)
    if n < 1e-9:
        return float("nan")
    return float(math.degrees(math.acos(float(np.clip(np.dot(f, d / n), -1.0, 1.0)))))


class PhotoViewSampler:
    """Draw photo-like views of a scene's task objects.

    Args:
        scene: the scene (with its navigable floor and object fronts).
        sim: a simulator of the scene whose intrinsics are the photo camera's.
        config: the photographer's habits.
        rng: random generator.
    """

    def __init__(self, scene: Scene, sim: Simulator, config: PhotoViewConfig, rng: np.random.Generator) -> None:
        self.scene, self.sim, self.cfg, self.rng = scene, sim, config.validate(), rng
        self.silhouette = ObjectSilhouette(scene, sim.renderer)
        self.by_class: dict[int, list[int]] = {}
        for inst in scene.task_instances():
            if inst.yaw is not None:
                self.by_class.setdefault(inst.class_id, []).append(inst.id)
        if not self.by_class:
            raise InputError("the scene has no task-class object with a known front (instance yaw); "
                             "photo-like views need a generated scene (`lookaround sim scene`)")
        self.classes = sorted(self.by_class)

    def _try(self, iid: int) -> PhotoView | None:
        cfg, rng, sc, intr = self.cfg, self.rng, self.scene, self.sim.intrinsics
        verts = self.silhouette.vertices(iid)
        lo, hi = verts.min(0), verts.max(0)
        centre = (lo + hi) / 2
        radius = float(np.linalg.norm(hi - lo) / 2)
        # First guess of the distance from the object's larger horizontal extent and the horizontal
        # field of view; the fill is then measured on the rendered silhouette.
        half_w = 0.5 * float(max(hi[0] - lo[0], hi[1] - lo[1]))
        half = math.atan(intr.width / intr.fx / 2)
        front = sc.instances[iid].front()
        assert front is not None and sc.nav is not None  # candidates have a known front; generated scenes a floor grid
        for _ in range(cfg.tries):
            f = rng.uniform(*cfg.fill)
            dist = half_w / math.tan(max(f * half, 1e-3)) + half_w * 0.5
            h = sc.floor_z + rng.uniform(*cfg.eye_height_m)
            dz = h - centre[2]
            if dist <= abs(dz) + 0.3:  # a low object close up: seen from above, a little farther
                dist = abs(dz) + rng.uniform(0.3, 0.8)
            horiz = math.sqrt(dist * dist - dz * dz)
            a = math.radians(rng.uniform(-cfg.max_front_angle_deg, cfg.max_front_angle_deg))
            c, s = math.cos(a), math.sin(a)
            direction = np.array([c * front[0] - s * front[1], s * front[0] + c * front[1]])
            eye_xy = centre[:2] + horiz * direction
            if not sc.nav.is_free(eye_xy[None, :], cfg.clearance_m)[0]:
                continue
            aim = centre + rng.uniform(-1, 1, 3) * cfg.aim_jitter * radius
            T = look_at(np.array([eye_xy[0], eye_xy[1], h]), aim, math.radians(rng.normal(0.0, cfg.roll_deg)))
            if not project_inside(verts, T, intr, cfg.margin_px):
                continue
            solo = self.silhouette.mask(iid, T, intr)
            n_solo = int(solo.sum())
            if n_solo == 0:
                continue
            ys, xs = np.nonzero(solo)
            box = (int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max()))
            fill = max((box[2] - box[0] + 1) / intr.width, (box[3] - box[1] + 1) / intr.height)
            if not cfg.fill[0] <= fill <= cfg.fill[1]:
                continue
            out = self.sim.renderer.render(T, intr, shading=False)
            visible = float(np.count_nonzero((out.instance == iid) & solo)) / n_solo
            if visible < cfg.min_visible:
                continue
            return PhotoView(T, iid, sc.instances[iid].category, float(np.linalg.norm(T[:3, 3] - centre)),
                             front_angle_deg(sc, iid, eye_xy, centre[:2]), float(h - sc.floor_z), visible, float(fill), box)
        return None

    def sample(self) -> PhotoView:
        """One photo-like view (a uniformly drawn class, then one of its objects).

        Raises:
            InputError: if no view satisfying the constraints was found.
        """
        for _ in range(self.cfg.object_tries):
            cls = self.classes[int(self.rng.integers(len(self.classes)))]
            ids = self.by_class[cls]
            view = self._try(ids[int(self.rng.integers(len(ids)))])
            if view is not None:
                return view
        raise InputError(f"no photo-like view found after {self.cfg.object_tries} objects x {self.cfg.tries} tries; "
                         "loosen fill, min_visible or max_front_angle_deg")


def sample_photo_views(scene: Scene, n: int, config: PhotoViewConfig | None = None, sim_config: SimConfig | None = None,
                       seed: int = 0) -> tuple[Simulator, list[PhotoView]]:
    """``n`` photo-like views of a scene (poses and their checked facts; nothing rendered in colour).

    Returns:
        The simulator (photo camera intrinsics) and the views.
    """
    cfg = (config or PhotoViewConfig()).validate()
    scfg = sim_config or SimConfig(seed=seed)
    scfg.hfov_deg = cfg.hfov_deg
    sim = Simulator(scene, scfg)
    sampler = PhotoViewSampler(scene, sim, cfg, np.random.default_rng([seed, 7]))
    return sim, [sampler.sample() for _ in range(n)]


def write_photoset(scene: Scene, out: Path | str, n: int, config: PhotoViewConfig | None = None,
                   sim_config: SimConfig | None = None, min_area_px: int | None = None, overwrite: bool = False,
                   progress: Progress | None = None) -> dict:
    """Write a dataset of ``n`` photo-like views with ground truth of every visible task object.

    Besides the usual dataset files, ``annotations/photo_views.json`` records each view's subject,
    distance, angle to its front, eye height, visible fraction and fill, and the configuration.

    Returns:
        A summary: frames, annotations, per-class counts of the photographed subjects.

    Raises:
        InputError: if ``n`` < 1 or no view can be found.
        OutputExistsError: if ``out`` exists and ``overwrite`` is false.
    """
    from lookaround_cli.sim.recorder import ground_truth_info, min_area_for

    if n < 1:
        raise InputError(f"`n` must be at least 1, got {n}")
    cfg = (config or PhotoViewConfig()).validate()
    scfg = sim_config or SimConfig()
    scfg.hfov_deg = cfg.hfov_deg
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise OutputExistsError(f"{out}: output exists; choose another `out` or pass `overwrite=True`")
    sim = Simulator(scene, scfg)
    sampler = PhotoViewSampler(scene, sim, cfg, np.random.default_rng([scfg.seed, 7]))
    min_area = min_area_px if min_area_px is not None else min_area_for(scfg.width, scfg.height)
    lut = scene.instance_class_lut()
    episode = f"photos-{scene.meta.get('style', 'scene')}-{scene.meta.get('seed', 0)}"
    images: list[dict] = []
    anns: list[dict] = []
    views: list[dict] = []
    subjects: dict[str, int] = {}
    source = {"simulator": f"lookaround {__version__}", "scene": dict(scene.meta), "kind": "photo views",
              "noise": scfg.noise, "pose_source": "simulator ground truth", "photo_views": _config_dict(cfg)}
    with DatasetWriter(out, overwrite=overwrite, rgb_format="png", source=source) as ds:
        ds.add_camera("camera", sim.intrinsics)
        for k in range(n):
            view = sampler.sample()
            obs: Observation = sim.render_at(view.T_world_cam, sim.stamp_ns(k), k)
            rec = ds.add_frame(rgb=obs.rgb, depth_m=obs.depth, T_world_cam=obs.T_world_cam, stamp_ns=sim.stamp_ns(k),
                               camera="camera", episode=episode)
            images.append(make_image(k, scfg.width, scfg.height, rec.rgb, stamp_ns=int(rec.stamp_ns)))
            anns += annotations_from_instances(obs.instance, lut, k, len(anns) + 1, min_area)
            views.append(dict(view.to_dict(), image_id=k))
            subjects[view.category] = subjects.get(view.category, 0) + 1
            if progress is not None:
                progress(k + 1, n)
        ds.write_annotations("ground_truth", make_coco(images, anns, scene.classes, ground_truth_info(scene, sim, {"kind": "photo views"})))
    write_json_atomic(out / "annotations" / "photo_views.json", {"config": _config_dict(cfg), "views": views})
    return {"out": str(out), "frames": n, "annotations": len(anns), "subjects": subjects}


def _config_dict(cfg: PhotoViewConfig) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()}


__all__ = ["PhotoView", "PhotoViewConfig", "PhotoViewSampler", "ObjectSilhouette", "look_at", "project_inside",
           "front_angle_deg", "sample_photo_views", "write_photoset"]
