"""The simulator's scene: geometry with per-triangle instance and material ids, and its file format.

A scene folder holds::

    scene.json   format/version, task classes, instances (id, category, class id), materials,
                 lights, camera and sensor-noise defaults, rooms, navigable-floor metadata, origin
    mesh.ply     binary PLY: vertices (x, y, z, red, green, blue) and triangles with the face
                 properties ``instance`` (int, 0 = unlabelled) and ``material`` (int)
    nav.png      traversable floor, 8-bit (255 = traversable), row 0 = lowest y (see NavGrid)
    topdown.png  a picture of the scene from above (north = +y up)

Instance ids are >= 1 and unique in the scene; ``class_id`` is the index in ``classes`` plus one
(0 = background: walls, floor, distractors). World frame: metres, z up, floor at ``floor_z``.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from lookaround_cli import __version__
from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.errors import InputError
from lookaround_cli.io.atomic import write_json_atomic
from lookaround_cli.io.coco import read_json
from lookaround_cli.sim.materials import Material
from lookaround_cli.sim.navigation import NavGrid
from lookaround_cli.sim.noise import ColorNoiseConfig, DepthNoiseConfig
from lookaround_cli.sim.ply import read_ply, write_ply
from lookaround_cli.sim.styles import CameraStyle, LightingStyle, ViewStyle

SCENE_FORMAT = "lookaround-scene"
SCENE_VERSION = 1


@dataclass
class Instance:
    """One object (or structural element) of a scene.

    Attributes:
        id: instance id (>= 1, unique in the scene).
        category: free-form category name (``couch``, ``chair``, ``wall``...).
        class_id: task class index (1..K) or 0 for background.
        room: name of the room it stands in, when known.
        template: the part template it was built from, when generated.
        yaw: heading of the object's front (rad, about z from +x): its front faces world
            ``(-sin yaw, cos yaw, 0)`` (the template's local +y); None when unknown (structure,
            imported meshes).
    """

    id: int
    category: str
    class_id: int = 0
    room: str | None = None
    template: str | None = None
    yaw: float | None = None

    def front(self) -> np.ndarray | None:
        """(2,) unit world x-y direction the object's front faces, or None when unknown."""
        if self.yaw is None:
            return None
        return np.array([-np.sin(self.yaw), np.cos(self.yaw)])

    def to_dict(self) -> dict:
        d = {"id": self.id, "category": self.category, "class_id": self.class_id}
        if self.room is not None:
            d["room"] = self.room
        if self.template is not None:
            d["template"] = self.template
        if self.yaw is not None:
            d["yaw"] = float(self.yaw)
        return d


@dataclass
class PointLight:
    """A point light (a ceiling lamp).

    Attributes:
        position: (3,) world position (m).
        region: optional ``(xmin, ymin, xmax, ymax)`` (m) of the room it lights; surfaces in
            that region take their light from this lamp, others from the nearest lamp.
    """

    position: tuple[float, float, float]
    region: tuple[float, float, float, float] | None = None

    def to_dict(self) -> dict:
        return {"position": [float(v) for v in self.position], "region": None if self.region is None else [float(v) for v in self.region]}


@dataclass
class Room:
    """An axis-aligned room of a generated apartment: ``rect = (xmin, ymin, xmax, ymax)`` (m)."""

    name: str
    kind: str
    rect: tuple[float, float, float, float]

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, "rect": [float(v) for v in self.rect]}


@dataclass
class Scene:
    """A renderable, navigable scene.

    Attributes:
        vertices: (V, 3) float32 positions (m).
        triangles: (M, 3) int32 vertex indices.
        tri_instance: (M,) int32 instance id per triangle (0 = unlabelled background).
        tri_material: (M,) int32 index into ``materials``.
        instances: id -> :class:`Instance`.
        materials: the materials.
        classes: task class names (class id = index + 1).
        lights: ceiling lamps.
        lighting: light levels and colours.
        camera: default camera mounting and optics for this scene's style.
        depth_noise, color_noise: default sensor noise for this scene's style.
        floor_z: floor height (m).
        nav: traversable floor (computed on generation/import).
        rooms: rooms of a generated apartment (empty for imported meshes).
        meta: provenance (style, seed, generator, source file).
        view: view-dependent appearance (gloss, auto-exposure, glare, motion blur), or None.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    tri_instance: np.ndarray
    tri_material: np.ndarray
    instances: dict[int, Instance]
    materials: list[Material]
    classes: tuple[str, ...] = DEFAULT_TASK_CLASSES
    lights: list[PointLight] = field(default_factory=list)
    lighting: LightingStyle = field(default_factory=LightingStyle)
    camera: CameraStyle = field(default_factory=CameraStyle)
    depth_noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    color_noise: ColorNoiseConfig = field(default_factory=ColorNoiseConfig)
    floor_z: float = 0.0
    nav: NavGrid | None = None
    rooms: list[Room] = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    view: ViewStyle | None = None

    def validate(self) -> "Scene":
        """Check array shapes and id ranges.

        Raises:
            InputError: naming the inconsistency.
        """
        m = len(self.triangles)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise InputError(f"scene vertices must be (V, 3), got {self.vertices.shape}")
        if self.triangles.ndim != 2 or self.triangles.shape[1] != 3:
            raise InputError(f"scene triangles must be (M, 3), got {self.triangles.shape}")
        if m and (self.triangles.min() < 0 or self.triangles.max() >= len(self.vertices)):
            raise InputError("scene triangles index vertices that do not exist")
        if self.tri_instance.shape != (m,) or self.tri_material.shape != (m,):
            raise InputError("scene needs one instance id and one material id per triangle")
        if m and (self.tri_material.min() < 0 or self.tri_material.max() >= len(self.materials)):
            raise InputError("scene triangles use a material that is not in the material table")
        unknown = set(np.unique(self.tri_instance).tolist()) - set(self.instances) - {0}
        if unknown:
            raise InputError(f"scene triangles use instance ids missing from the instance table: {sorted(unknown)[:5]}")
        for inst in self.instances.values():
            if not 0 <= inst.class_id <= len(self.classes):
                raise InputError(f"instance {inst.id}: class id {inst.class_id} outside 0..{len(self.classes)}")
        return self

    def instance_class_lut(self) -> np.ndarray:
        """(max_id + 1,) uint8: class id of every instance id (0 for unknown ids)."""
        n = max(self.instances, default=0) + 1
        lut = np.zeros(n, np.uint8)
        for i, inst in self.instances.items():
            lut[i] = inst.class_id
        return lut

    def task_instances(self) -> list[Instance]:
        """Instances of the task classes (class id >= 1), by id."""
        return [self.instances[i] for i in sorted(self.instances) if self.instances[i].class_id > 0]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo (3,), hi (3,)) of the geometry (m)."""
        return self.vertices.min(0), self.vertices.max(0)

    def summary(self) -> dict:
        """Counts for people: triangles, instances per task class, rooms, navigable area."""
        per_class = {c: 0 for c in self.classes}
        for inst in self.task_instances():
            per_class[self.classes[inst.class_id - 1]] += 1
        out = {"triangles": int(len(self.triangles)), "instances": len(self.instances), "task_instances": per_class,
               "rooms": [r.kind for r in self.rooms]}
        if self.nav is not None:
            out["navigable_m2"] = round(self.nav.free_area_m2(0.18), 2)
        out.update({k: v for k, v in self.meta.items() if k in ("style", "seed")})
        return out

    # ----------------------------------------------------------------- file format
    def save(self, out: Path | str, overwrite: bool = False, topdown: np.ndarray | None = None) -> Path:
        """Write the scene folder atomically (temporary folder, then rename).

        Args:
            out: target folder.
            overwrite: replace an existing folder.
            topdown: optional (H, W, 3) uint8 RGB picture saved as ``topdown.png``.

        Raises:
            OutputExistsError: if ``out`` exists, is not empty and ``overwrite`` is false.
        """
        out = Path(out)
        from lookaround_cli.io.output_dir import prepare_output_dir

        prepare_output_dir(out, overwrite, ("scene",))
        self.validate()
        tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        try:
            colours = np.zeros((len(self.vertices), 3), np.uint8)
            if len(self.triangles):
                mat_rgb = np.array([m.rgb for m in self.materials], float)
                colours[self.triangles.reshape(-1)] = np.clip(np.repeat(mat_rgb[self.tri_material], 3, axis=0) * 255, 0, 255).astype(np.uint8)
            write_ply(tmp / "mesh.ply", self.vertices, self.triangles,
                      vertex_props={"red": colours[:, 0], "green": colours[:, 1], "blue": colours[:, 2]},
                      face_props={"instance": self.tri_instance.astype(np.int32), "material": self.tri_material.astype(np.int32)},
                      comments=[f"lookaround scene {self.meta.get('style', '')} seed {self.meta.get('seed', '')}"])
            meta = {
                "format": SCENE_FORMAT, "version": SCENE_VERSION, "created_by": f"lookaround {__version__}",
                "mesh": "mesh.ply", "classes": list(self.classes), "floor_z": float(self.floor_z),
                "instances": [self.instances[i].to_dict() for i in sorted(self.instances)],
                "materials": [m.to_dict() for m in self.materials],
                "lights": [li.to_dict() for li in self.lights],
                "lighting": self.lighting.to_dict(),
                "camera": dict(self.camera.__dict__),
                "noise": {"depth": dict(self.depth_noise.__dict__), "color": self.color_noise.to_dict()},
                "rooms": [r.to_dict() for r in self.rooms],
                "meta": self.meta,
            }
            if self.view is not None:
                meta["view"] = self.view.to_dict()
            if self.nav is not None:
                cv2.imwrite(str(tmp / "nav.png"), self.nav.traversable.astype(np.uint8) * 255)
                meta["nav"] = dict(self.nav.to_meta(), file="nav.png")
            if topdown is not None:
                cv2.imwrite(str(tmp / "topdown.png"), cv2.cvtColor(topdown, cv2.COLOR_RGB2BGR))
            write_json_atomic(tmp / "scene.json", meta)
            if out.exists():
                old = out.parent / f".{out.name}.old-{os.getpid()}"
                os.replace(out, old)
                os.replace(tmp, out)
                shutil.rmtree(old, ignore_errors=True)
            else:
                out.parent.mkdir(parents=True, exist_ok=True)
                os.replace(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return out

    @staticmethod
    def load(path: Path | str) -> "Scene":
        """Read a scene folder (or its ``scene.json``).

        Raises:
            InputError: if the folder is not a complete scene.
        """
        path = Path(path)
        root = path.parent if path.name == "scene.json" else path
        meta_path = root / "scene.json"
        if not meta_path.is_file():
            raise InputError(f"{root}: not a lookaround scene (scene.json missing); create one with `lookaround sim scene` or `lookaround sim import`")
        meta = read_json(meta_path, "scene file")
        if meta.get("format") != SCENE_FORMAT:
            raise InputError(f"{meta_path}: format is {meta.get('format')!r}, expected {SCENE_FORMAT!r}")
        if int(meta.get("version", 0)) > SCENE_VERSION:
            raise InputError(f"{meta_path}: scene version {meta['version']} is newer than this tool supports; upgrade lookaround")
        mesh_path = root / meta.get("mesh", "mesh.ply")
        if not mesh_path.is_file():
            raise InputError(f"{mesh_path}: scene mesh missing")
        ply = read_ply(mesh_path)
        v, f = ply["vertex"], ply["face"]
        vertices = np.stack([v["x"], v["y"], v["z"]], 1).astype(np.float32)
        tris = f["vertex_indices"].astype(np.int32)
        inst = f.get("instance", np.zeros(len(tris), np.int32)).astype(np.int32)
        mat = f.get("material", np.zeros(len(tris), np.int32)).astype(np.int32)
        instances = {int(d["id"]): Instance(int(d["id"]), str(d["category"]), int(d.get("class_id", 0)), d.get("room"), d.get("template"),
                                            float(d["yaw"]) if d.get("yaw") is not None else None)
                     for d in meta.get("instances", [])}
        materials = [Material.from_dict(d) for d in meta.get("materials", [])] or [Material((0.7, 0.7, 0.7))]
        nav = None
        if "nav" in meta:
            nm = meta["nav"]
            img = cv2.imread(str(root / nm.get("file", "nav.png")), cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise InputError(f"{root / nm.get('file', 'nav.png')}: cannot read the navigable-floor image")
            nav = NavGrid(np.asarray(nm["origin"], float), float(nm["cell_m"]), img > 127, float(nm.get("floor_z", 0.0)),
                          float(nm.get("step_m", 0.05)), float(nm.get("height_m", 1.25)))
        dn, cn = meta.get("noise", {}).get("depth", {}), meta.get("noise", {}).get("color", {})
        cam = CameraStyle(**{k: val for k, val in meta.get("camera", {}).items() if hasattr(CameraStyle(), k)})
        depth_noise = DepthNoiseConfig(**{k: val for k, val in dn.items() if hasattr(DepthNoiseConfig(), k)})
        cn = {k: (tuple(val) if isinstance(val, list) else val) for k, val in cn.items() if hasattr(ColorNoiseConfig(), k)}
        scene = Scene(
            vertices=vertices, triangles=tris, tri_instance=inst, tri_material=mat, instances=instances,
            materials=materials, classes=tuple(meta.get("classes", DEFAULT_TASK_CLASSES)),
            lights=[PointLight(tuple(d["position"]), tuple(d["region"]) if d.get("region") else None) for d in meta.get("lights", [])],
            lighting=LightingStyle.from_dict(meta.get("lighting", {})), camera=cam, depth_noise=depth_noise,
            color_noise=ColorNoiseConfig(**cn), floor_z=float(meta.get("floor_z", 0.0)), nav=nav,
            rooms=[Room(d["name"], d["kind"], tuple(d["rect"])) for d in meta.get("rooms", [])], meta=dict(meta.get("meta", {})),
            view=ViewStyle.from_dict(meta["view"]) if meta.get("view") else None,
        )
        return scene.validate()
