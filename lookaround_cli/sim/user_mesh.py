"""Load a user's mesh (a scan of their room) as a simulator scene.

Formats: PLY (ASCII or binary; labels as a face or vertex property such as ``instance``,
``objectId``, ``label``), OBJ (each ``o``/``g`` group is an instance; ``usemtl`` colours from the
``.mtl``'s ``Kd``), glTF 2.0 / GLB (each mesh node is an instance; base colour factors and
``COLOR_0``). A separate labels file (``.npy``, or text with one integer per line) with one
instance id per face or per vertex overrides what the mesh carries. A class table maps instance
ids or group names to category names: JSON ``{"3": "couch", "sofa_1": "couch"}``,
``{"instances": [{"id": 3, "category": "couch"}]}``, or text lines ``3 couch``. Category names
are matched to the task classes with common synonyms (``sofa`` -> couch, ``plant`` -> potted
plant, ``table`` -> dining table, ``television``/``monitor`` -> tv); anything else is background.
Without a class table, group/node names containing a task class name (or synonym) are used.

Axes: PLY and OBJ are taken as z-up unless ``up_axis="y"``; glTF is y-up by specification and is
rotated to z-up. The floor height is estimated (the lowest large horizontal area) unless given.
"""

from __future__ import annotations

import base64
import json
import math
import re
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.errors import InputError
from lookaround_cli.sim.materials import Material
from lookaround_cli.sim.navigation import compute_nav_grid
from lookaround_cli.sim.ply import read_ply
from lookaround_cli.sim.scene import Instance, PointLight, Scene
from lookaround_cli.sim.styles import get_style

#: Synonyms of the task classes (lower case, without spaces/underscores).
SYNONYMS = {
    "couch": "couch", "sofa": "couch", "settee": "couch",
    "pottedplant": "potted plant", "plant": "potted plant", "houseplant": "potted plant", "flowerpot": "potted plant",
    "bed": "bed", "toilet": "toilet", "wc": "toilet",
    "tv": "tv", "tvmonitor": "tv", "television": "tv", "monitor": "tv",
    "diningtable": "dining table", "table": "dining table",
}
_LABEL_PROPS = ("instance", "instance_id", "instanceid", "objectid", "object_id", "label", "segment", "segment_id")
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@dataclass
class UserMeshOptions:
    """Import options.

    Attributes:
        labels: optional labels file (one instance id per face or per vertex).
        classes: optional class table file.
        label_property: PLY property holding instance ids (default: the first of ``instance``,
            ``instance_id``, ``objectId``, ``label``, ``segment`` present).
        up_axis: ``"z"``, ``"y"`` or ``"auto"`` (glTF y, others z).
        scale: multiply coordinates (e.g. 0.001 for millimetres).
        floor_z: floor height after scaling and rotation (m); estimated when None.
        style: style family for lighting, camera and noise defaults.
        agent_height_m: body height for the navigable floor (m).
        nav_cell_m: navigable-floor cell size (m).
    """

    labels: Path | None = None
    classes: Path | None = None
    label_property: str | None = None
    up_axis: str = "auto"
    scale: float = 1.0
    floor_z: float | None = None
    style: str = "source"
    agent_height_m: float = 1.25
    nav_cell_m: float = 0.025


def canonical_class(name: str, classes: tuple[str, ...] = DEFAULT_TASK_CLASSES) -> str | None:
    """The task class a category name denotes (exact, synonym or contained word), or None."""
    key = re.sub(r"[\s_\-]+", "", name.lower())
    if name.lower() in classes:
        return name.lower()
    if key in SYNONYMS and SYNONYMS[key] in classes:
        return SYNONYMS[key]
    for word in re.split(r"[^a-z]+", name.lower()):
        if word in SYNONYMS and SYNONYMS[word] in classes:
            return SYNONYMS[word]
    for syn in sorted(SYNONYMS, key=len, reverse=True):
        if len(syn) >= 4 and syn in key and SYNONYMS[syn] in classes:
            return SYNONYMS[syn]
    return None


# ----------------------------------------------------------------------------- readers
@dataclass
class _Raw:
    vertices: np.ndarray  # (V, 3) float64
    triangles: np.ndarray  # (M, 3) int64
    face_label: np.ndarray | None = None  # (M,) int
    vertex_label: np.ndarray | None = None  # (V,) int
    face_rgb: np.ndarray | None = None  # (M, 3) float in [0, 1]
    group_names: dict[int, str] | None = None  # label -> name


def _read_ply(path: Path, prop: str | None) -> _Raw:
    ply = read_ply(path)
    if "vertex" not in ply or "face" not in ply:
        raise InputError(f"{path}: PLY needs vertex and face elements (point clouds cannot be rendered)")
    v, f = ply["vertex"], ply["face"]
    V = np.stack([v["x"], v["y"], v["z"]], 1).astype(np.float64)
    F = f["vertex_indices"].astype(np.int64)
    raw = _Raw(V, F)
    names = [prop] if prop else list(_LABEL_PROPS)
    lower_f = {k.lower(): k for k in f}
    lower_v = {k.lower(): k for k in v}
    for n in names:
        if n.lower() in lower_f:
            raw.face_label = np.asarray(f[lower_f[n.lower()]]).astype(np.int64)
            break
        if n.lower() in lower_v:
            raw.vertex_label = np.asarray(v[lower_v[n.lower()]]).astype(np.int64)
            break
    else:
        if prop:
            raise InputError(f"{path}: no face or vertex property {prop!r} (has faces: {sorted(f)}, vertices: {sorted(v)})")
    if all(c in v for c in ("red", "green", "blue")):
        rgb = np.stack([v["red"], v["green"], v["blue"]], 1).astype(np.float64)
        rgb = rgb / (255.0 if rgb.max() > 1.0 else 1.0)
        raw.face_rgb = rgb[F].mean(1)
    elif all(c in f for c in ("red", "green", "blue")):
        raw.face_rgb = np.stack([f["red"], f["green"], f["blue"]], 1).astype(np.float64) / 255.0
    return raw


def _read_mtl(path: Path) -> dict[str, tuple[float, float, float]]:
    out: dict[str, tuple[float, float, float]] = {}
    name = None
    if not path.is_file():
        return out
    for line in path.read_text(errors="replace").splitlines():
        t = line.split()
        if not t:
            continue
        if t[0] == "newmtl" and len(t) > 1:
            name = " ".join(t[1:])
        elif t[0] == "Kd" and name is not None and len(t) >= 4:
            out[name] = (float(t[1]), float(t[2]), float(t[3]))
    return out


def _read_obj(path: Path) -> _Raw:
    verts: list[list[float]] = []
    tris: list[tuple[int, int, int]] = []
    tri_group: list[int] = []
    tri_mat: list[str | None] = []
    groups: dict[str, int] = {}
    group = 0
    mtl: dict[str, tuple[float, float, float]] = {}
    cur_mat = None
    for line in path.read_text(errors="replace").splitlines():
        t = line.split()
        if not t:
            continue
        if t[0] == "v" and len(t) >= 4:
            verts.append([float(t[1]), float(t[2]), float(t[3])])
        elif t[0] == "f" and len(t) >= 4:
            idx = []
            for tok in t[1:]:
                i = int(tok.split("/")[0])
                idx.append(i - 1 if i > 0 else len(verts) + i)
            for k in range(1, len(idx) - 1):
                tris.append((idx[0], idx[k], idx[k + 1]))
                tri_group.append(group)
                tri_mat.append(cur_mat)
        elif t[0] in ("o", "g") and len(t) > 1:
            name = " ".join(t[1:])
            group = groups.setdefault(name, len(groups) + 1)
        elif t[0] == "usemtl" and len(t) > 1:
            cur_mat = " ".join(t[1:])
        elif t[0] == "mtllib" and len(t) > 1:
            mtl.update(_read_mtl(path.parent / " ".join(t[1:])))
    if not tris:
        raise InputError(f"{path}: OBJ has no faces")
    raw = _Raw(np.asarray(verts, np.float64), np.asarray(tris, np.int64))
    if groups:
        raw.face_label = np.asarray(tri_group, np.int64)
        raw.group_names = {i: n for n, i in groups.items()}
    if mtl:
        raw.face_rgb = np.array([mtl.get(m, (0.7, 0.7, 0.7)) if m else (0.7, 0.7, 0.7) for m in tri_mat])
    return raw


_GL_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_GL_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def _node_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T
    T = np.eye(4)
    if "scale" in node:
        T = T @ np.diag(list(node["scale"]) + [1.0])
    if "rotation" in node:
        from scipy.spatial.transform import Rotation

        R = np.eye(4)
        R[:3, :3] = Rotation.from_quat(node["rotation"]).as_matrix()
        T = R @ T
    if "translation" in node:
        T[:3, 3] += node["translation"]
    return T


def _read_gltf(path: Path) -> _Raw:
    data = path.read_bytes()
    bin_chunk = b""
    if data[:4] == b"glTF":
        _, _, total = struct.unpack_from("<III", data, 0)
        pos, doc = 12, None
        while pos < min(total, len(data)):
            length, kind = struct.unpack_from("<II", data, pos)
            chunk = data[pos + 8:pos + 8 + length]
            if kind == 0x4E4F534A:
                doc = json.loads(chunk.decode("utf-8"))
            elif kind == 0x004E4942:
                bin_chunk = chunk
            pos += 8 + length
        if doc is None:
            raise InputError(f"{path}: GLB without a JSON chunk")
    else:
        try:
            doc = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise InputError(f"{path}: not a glTF file ({e})") from None
    buffers = []
    for b in doc.get("buffers", []):
        uri = b.get("uri")
        if uri is None:
            buffers.append(bin_chunk)
        elif uri.startswith("data:"):
            buffers.append(base64.b64decode(uri.split(",", 1)[1]))
        else:
            buffers.append((path.parent / uri).read_bytes())

    def accessor(i: int) -> np.ndarray:
        a = doc["accessors"][i]
        bv = doc["bufferViews"][a["bufferView"]]
        dt = np.dtype(_GL_DTYPES[a["componentType"]])
        n = _GL_NCOMP[a["type"]]
        off = bv.get("byteOffset", 0) + a.get("byteOffset", 0)
        stride = bv.get("byteStride", 0)
        buf = buffers[bv["buffer"]]
        if stride and stride != dt.itemsize * n:
            rows = np.frombuffer(buf, np.uint8, a["count"] * stride, off).reshape(a["count"], stride)[:, :dt.itemsize * n]
            arr = rows.copy().view(dt).reshape(a["count"], n)
        else:
            arr = np.frombuffer(buf, dt, a["count"] * n, off).reshape(a["count"], n)
        if a.get("normalized") and dt.kind in "iu":
            arr = arr.astype(np.float64) / np.iinfo(dt.type).max
        return arr

    verts, tris, labels, rgbs, names = [], [], [], [], {}
    count = 0
    scene_nodes = doc.get("scenes", [{}])[doc.get("scene", 0)].get("nodes") if doc.get("scenes") else None
    nodes = doc.get("nodes", [])
    stack = [(i, np.eye(4)) for i in (scene_nodes if scene_nodes is not None else range(len(nodes)))]
    label = 0
    while stack:
        ni, parent = stack.pop()
        node = nodes[ni]
        T = parent @ _node_matrix(node)
        stack += [(c, T) for c in node.get("children", [])]
        if "mesh" not in node:
            continue
        mesh = doc["meshes"][node["mesh"]]
        label += 1
        names[label] = node.get("name") or mesh.get("name") or f"mesh{node['mesh']}"
        for prim in mesh.get("primitives", []):
            if prim.get("mode", 4) != 4:
                continue
            P = accessor(prim["attributes"]["POSITION"]).astype(np.float64)
            P = P @ T[:3, :3].T + T[:3, 3]
            idx = accessor(prim["indices"]).reshape(-1).astype(np.int64) if "indices" in prim else np.arange(len(P))
            F = idx.reshape(-1, 3)
            col = np.array([0.7, 0.7, 0.7])
            if "material" in prim:
                mat = doc.get("materials", [])[prim["material"]]
                col = np.asarray(mat.get("pbrMetallicRoughness", {}).get("baseColorFactor", [0.7, 0.7, 0.7, 1]))[:3]
            if "COLOR_0" in prim["attributes"]:
                c = accessor(prim["attributes"]["COLOR_0"]).astype(np.float64)[:, :3]
                c = c / (255.0 if c.max() > 1.0 else 1.0)
                frgb = c[F].mean(1) * col
            else:
                frgb = np.tile(col, (len(F), 1))
            verts.append(P)
            tris.append(F + count)
            labels.append(np.full(len(F), label))
            rgbs.append(frgb)
            count += len(P)
    if not tris:
        raise InputError(f"{path}: glTF has no triangle meshes")
    return _Raw(np.concatenate(verts), np.concatenate(tris), np.concatenate(labels), None, np.concatenate(rgbs), names)


# ----------------------------------------------------------------------------- labels and classes
def read_labels(path: Path) -> np.ndarray:
    """(N,) int64 labels from ``.npy`` or a text file (one integer per line, or whitespace-separated)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: labels file not found")
    if path.suffix == ".npy":
        return np.load(path).reshape(-1).astype(np.int64)
    try:
        return np.array([int(float(t)) for t in path.read_text().split()], np.int64)
    except ValueError as e:
        raise InputError(f"{path}: labels must be integers ({e})") from None


def read_class_table(path: Path) -> dict[str, str]:
    """Instance id (as a string) or group name -> category name.

    Raises:
        InputError: if the file cannot be read.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: class table not found")
    text = path.read_text()
    try:
        d = json.loads(text)
    except json.JSONDecodeError:
        out = {}
        for line in text.splitlines():
            t = re.split(r"[,\t ]+", line.strip(), maxsplit=1)
            if len(t) == 2 and not line.lstrip().startswith("#"):
                out[t[0]] = t[1].strip()
        if not out:
            raise InputError(f"{path}: class table is neither JSON nor 'id name' lines") from None
        return out
    if isinstance(d, dict) and isinstance(d.get("instances"), list):
        return {str(e.get("id", e.get("instance_id"))): str(e.get("category", e.get("class", e.get("label")))) for e in d["instances"]}
    if isinstance(d, dict) and isinstance(d.get("instances"), dict):
        d = d["instances"]
    if isinstance(d, list):
        return {str(i): str(n) for i, n in enumerate(d)}
    if not isinstance(d, dict):
        raise InputError(f"{path}: class table must map instance ids or names to categories")
    return {str(k): str(v) for k, v in d.items()}


def estimate_floor_z(vertices: np.ndarray, triangles: np.ndarray, bin_m: float = 0.02) -> float:
    """Height of the lowest large horizontal area (the floor), area-weighted (m)."""
    tri = vertices[triangles]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(n, axis=1) / 2
    nz = np.abs(n[:, 2]) / np.maximum(2 * area, 1e-12)
    z = tri[:, :, 2].mean(1)
    sel = nz > 0.9
    if not sel.any():
        raise InputError("the mesh has no horizontal surfaces; pass mesh.floor_z")
    z, w = z[sel], area[sel]
    lo = z.min()
    bins = np.floor((z - lo) / bin_m).astype(int)
    hist = np.bincount(bins, weights=w)
    big = np.flatnonzero(hist >= 0.3 * hist.max())
    b = int(big[0])
    m = bins == b
    return float(np.average(z[m], weights=w[m]))


def load_user_mesh(path: Path | str, options: UserMeshOptions | None = None) -> Scene:
    """Read a labelled mesh into a :class:`Scene` (with its navigable floor).

    Raises:
        InputError: on unreadable files or labels that do not match the mesh.
    """
    opt = options or UserMeshOptions()
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: mesh file not found")
    ext = path.suffix.lower()
    if ext == ".ply":
        raw = _read_ply(path, opt.label_property)
    elif ext == ".obj":
        raw = _read_obj(path)
    elif ext in (".glb", ".gltf"):
        raw = _read_gltf(path)
    else:
        raise InputError(f"{path}: unsupported mesh format {ext!r}; use .ply, .obj, .glb or .gltf")
    if len(raw.triangles) == 0:
        raise InputError(f"{path}: the mesh has no triangles")
    if raw.triangles.min() < 0 or raw.triangles.max() >= len(raw.vertices):
        raise InputError(f"{path}: faces index vertices that do not exist")
    nf, nv = len(raw.triangles), len(raw.vertices)
    if opt.labels is not None:
        lab = read_labels(opt.labels)
        if len(lab) == nf:
            raw.face_label, raw.vertex_label = lab, None
        elif len(lab) == nv:
            raw.face_label, raw.vertex_label = None, lab
        else:
            raise InputError(f"{opt.labels}: {len(lab)} labels, but the mesh has {nf} faces and {nv} vertices")
        raw.group_names = None
    if raw.face_label is None and raw.vertex_label is not None:
        vl = raw.vertex_label[raw.triangles]
        raw.face_label = np.where(vl[:, 1] == vl[:, 2], vl[:, 1], vl[:, 0])
    face_label = raw.face_label if raw.face_label is not None else np.zeros(nf, np.int64)
    # Axes and scale.
    up = opt.up_axis if opt.up_axis != "auto" else ("y" if ext in (".glb", ".gltf") else "z")
    if up not in ("y", "z"):
        raise InputError(f"mesh.up_axis must be y, z or auto, got {opt.up_axis!r}")
    V = raw.vertices * float(opt.scale)
    if up == "y":
        V = V @ Y_UP_TO_Z_UP.T
    floor_z = float(opt.floor_z) if opt.floor_z is not None else estimate_floor_z(V, raw.triangles)
    # Instances and classes.
    table = read_class_table(opt.classes) if opt.classes is not None else {}
    ids = np.unique(face_label[face_label > 0])
    instances: dict[int, Instance] = {}
    classes = DEFAULT_TASK_CLASSES
    for i in ids.tolist():
        name = (raw.group_names or {}).get(i)
        cat = table.get(str(i)) or (table.get(name) if name else None) or name or "object"
        task = canonical_class(cat, classes) if (table or name) else None
        instances[i] = Instance(int(i), task or cat, classes.index(task) + 1 if task else 0, None, None)
    # Materials from face colours, quantised.
    if raw.face_rgb is not None:
        q = np.clip(np.rint(np.asarray(raw.face_rgb) * 31), 0, 31).astype(np.int64)
        key = q[:, 0] * 1024 + q[:, 1] * 32 + q[:, 2]
        uniq, inv = np.unique(key, return_inverse=True)
        materials = [Material(((k // 1024) / 31, ((k // 32) % 32) / 31, (k % 32) / 31), "plain", 0.5, 0.05) for k in uniq.tolist()]
        tri_mat = inv.astype(np.int32)
    else:
        materials = [Material((0.7, 0.7, 0.7), "plain", 0.5, 0.1)]
        tri_mat = np.zeros(nf, np.int32)
    style = get_style(opt.style)
    lo, hi = V.min(0), V.max(0)
    lights = []
    nx, ny = max(1, math.ceil((hi[0] - lo[0]) / 3.0)), max(1, math.ceil((hi[1] - lo[1]) / 3.0))
    for ix in range(nx):
        for iy in range(ny):
            lights.append(PointLight((float(lo[0] + (ix + 0.5) * (hi[0] - lo[0]) / nx), float(lo[1] + (iy + 0.5) * (hi[1] - lo[1]) / ny),
                                      float(min(hi[2], floor_z + 2.6) - 0.3))))
    scene = Scene(
        vertices=V.astype(np.float32), triangles=raw.triangles.astype(np.int32), tri_instance=face_label.astype(np.int32),
        tri_material=tri_mat, instances=instances, materials=materials, classes=classes, lights=lights,
        lighting=style.lighting, camera=style.camera, depth_noise=style.depth_noise, color_noise=style.color_noise,
        floor_z=floor_z, meta={"source": str(path), "style": style.name, "up_axis": up, "scale": float(opt.scale)},
    )
    scene.validate()
    scene.nav = compute_nav_grid(scene.vertices, scene.triangles, floor_z, opt.nav_cell_m, 0.05, opt.agent_height_m)
    return scene
