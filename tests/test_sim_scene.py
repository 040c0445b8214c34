"""Scene generation (determinism, classes, physics common sense, free paths), file format, user meshes."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.errors import InputError
from lookaround_cli.sim.generator import generate_apartment
from lookaround_cli.sim.ply import read_ply, write_ply
from lookaround_cli.sim.scene import Scene
from lookaround_cli.sim.user_mesh import UserMeshOptions, canonical_class, load_user_mesh

STRUCTURE = {"wall", "floor", "ceiling", "window", "ceiling lamp", "rug"}


@pytest.fixture(scope="module")
def apartment() -> Scene:
    return generate_apartment(5, "target")


def test_same_seed_same_scene_and_all_classes(apartment):
    again = generate_apartment(5, "target")
    np.testing.assert_array_equal(again.vertices, apartment.vertices)
    np.testing.assert_array_equal(again.tri_instance, apartment.tri_instance)
    assert [m.to_dict() for m in again.materials] == [m.to_dict() for m in apartment.materials]
    other = generate_apartment(6, "target")
    assert other.vertices.shape != apartment.vertices.shape or not np.array_equal(other.vertices, apartment.vertices)
    present = {i.category for i in apartment.task_instances()}
    assert present == set(DEFAULT_TASK_CLASSES)
    for inst in apartment.task_instances():
        assert inst.class_id == DEFAULT_TASK_CLASSES.index(inst.category) + 1
    assert len(apartment.rooms) >= 4
    assert len({i.category for i in apartment.instances.values()} - STRUCTURE - set(DEFAULT_TASK_CLASSES)) >= 3  # distractors


def test_objects_stand_on_something_and_do_not_interpenetrate(apartment):
    sc = apartment
    objs = [i for i in sc.instances.values() if i.category not in STRUCTURE]
    bounds = {}
    for inst in objs:
        tri = sc.triangles[sc.tri_instance == inst.id]
        v = sc.vertices[np.unique(tri)]
        bounds[inst.id] = (v.min(0), v.max(0))
    # On the floor, on a support surface, or hung on a wall (only TVs): nothing floats or sinks.
    for inst in objs:
        lo, _ = bounds[inst.id]
        assert lo[2] >= -1e-4, inst
        if lo[2] > 0.02 and inst.category not in ("tv",):
            below = [j for j, (l2, h2) in bounds.items() if j != inst.id and abs(h2[2] - lo[2]) < 0.01]
            assert below, f"{inst} floats at z={lo[2]:.2f}"
    # No interpenetration: points sampled on one object are never deep inside a part of another one.
    # Each object is a union of closed parts (connected components of its triangles); inside/outside
    # is well defined per part.
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rng = np.random.default_rng(0)
    parts: dict[int, list[np.ndarray]] = {}
    for inst in objs:
        F = sc.triangles[sc.tri_instance == inst.id]
        n = len(sc.vertices)
        adj = coo_matrix((np.ones(2 * len(F)), (np.r_[F[:, 0], F[:, 1]], np.r_[F[:, 1], F[:, 2]])), shape=(n, n))
        _, lab = connected_components(adj, directed=False)
        comp = lab[F[:, 0]]
        parts[inst.id] = [F[comp == c] for c in np.unique(comp)]
    for inst in objs:
        lo, hi = bounds[inst.id]
        tri = sc.vertices[sc.triangles[sc.tri_instance == inst.id]]
        bary = rng.dirichlet(np.ones(3), size=(len(tri), 4))
        pts = np.einsum("mkc,mcd->mkd", bary, tri).reshape(-1, 3).astype(np.float32)
        for other in objs:
            if other.id == inst.id:
                continue
            olo, ohi = bounds[other.id]
            if np.any(lo > ohi + 0.01) or np.any(hi < olo - 0.01):
                continue
            for F in parts[other.id]:
                pv = sc.vertices[np.unique(F)]
                plo, phi = pv.min(0), pv.max(0)
                sel = np.all((pts > plo + 0.01) & (pts < phi - 0.01), axis=1)
                if not sel.any():
                    continue
                rc = o3d.t.geometry.RaycastingScene()
                rc.add_triangles(o3d.core.Tensor(sc.vertices), o3d.core.Tensor(F.astype(np.uint32)))
                q = o3d.core.Tensor(pts[sel])
                inside = rc.compute_occupancy(q, nsamples=3).numpy() > 0.5
                deep = rc.compute_distance(q).numpy() > 0.01
                assert not np.any(inside & deep), f"{inst.category} {inst.id} penetrates {other.category} {other.id}"


def test_free_paths_connect_rooms_and_reach_objects(apartment):
    sc = apartment
    free = sc.nav.free_mask(0.18)
    assert sc.nav.free_area_m2(0.18) > 15.0
    iy, ix = np.nonzero(free)
    xy = sc.nav.cell_to_world(iy, ix)
    for room in sc.rooms:
        x0, y0, x1, y1 = room.rect
        assert np.any((xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1)), f"{room.kind} unreachable"
    for inst in sc.task_instances():
        v = sc.vertices[np.unique(sc.triangles[sc.tri_instance == inst.id])]
        c = v[:, :2].mean(0)
        reach = np.linalg.norm(xy - c, axis=1).min()
        size = np.linalg.norm(v[:, :2].max(0) - v[:, :2].min(0)) / 2
        assert reach < size + 1.5, f"{inst.category} {inst.id} has no free floor near it"


def test_save_load_round_trip(apartment, tmp_path):
    out = apartment.save(tmp_path / "scene", topdown=np.zeros((4, 4, 3), np.uint8))
    back = Scene.load(out)
    np.testing.assert_array_equal(back.vertices, apartment.vertices)
    np.testing.assert_array_equal(back.triangles, apartment.triangles)
    np.testing.assert_array_equal(back.tri_instance, apartment.tri_instance)
    np.testing.assert_array_equal(back.tri_material, apartment.tri_material)
    np.testing.assert_array_equal(back.nav.traversable, apartment.nav.traversable)
    assert back.instances == apartment.instances
    assert back.camera == apartment.camera and back.lighting == apartment.lighting
    assert back.color_noise == apartment.color_noise and back.depth_noise == apartment.depth_noise
    with pytest.raises(Exception, match="exists"):
        apartment.save(out)
    with pytest.raises(InputError, match="not a lookaround scene"):
        Scene.load(tmp_path)


def _room_mesh() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 4 x 3 m room (floor quad + 4 walls as single faces) and a 'sofa' box; face labels."""
    from lookaround_cli.sim.mesh import MeshBuilder, box, quad

    mb = MeshBuilder()
    v, t = quad(np.array([[0, 0, 0], [4, 0, 0], [4, 3, 0], [0, 3, 0]]))
    mb.add(v, t, 1, 0)
    for x0, y0, x1, y1 in ((0, 0, 4, 0), (4, 0, 4, 3), (4, 3, 0, 3), (0, 3, 0, 0)):
        v, t = quad(np.array([[x0, y0, 0], [x0, y0, 2.5], [x1, y1, 2.5], [x1, y1, 0]]))
        mb.add(v, t, 2, 0)
    v, t = box((1.6, 0.8, 0.8), (2.0, 0.5, 0.4))
    mb.add(v, t, 3, 0)
    V, F, inst, _ = mb.build()
    return V, F, inst


def test_user_ply_with_face_labels_and_class_table(tmp_path):
    V, F, inst = _room_mesh()
    write_ply(tmp_path / "room.ply", V, F, face_props={"objectId": inst.astype(np.int32)})
    assert read_ply(tmp_path / "room.ply")["face"]["objectId"].tolist() == inst.tolist()
    (tmp_path / "classes.json").write_text(json.dumps({"1": "floor", "2": "wall", "3": "Sofa"}))
    sc = load_user_mesh(tmp_path / "room.ply", UserMeshOptions(classes=tmp_path / "classes.json"))
    assert sc.instances[3].category == "couch" and sc.instances[3].class_id == 1
    assert sc.instances[2].class_id == 0
    assert sc.floor_z == pytest.approx(0.0, abs=1e-6)
    assert sc.nav.free_area_m2(0.18) > 5.0
    # Per-vertex labels from a separate file override the mesh's own.
    vl = np.zeros(len(V), np.int64)
    vl[np.unique(F[inst == 3])] = 9
    np.save(tmp_path / "labels.npy", vl)
    (tmp_path / "classes.txt").write_text("9 couch\n")
    sc2 = load_user_mesh(tmp_path / "room.ply", UserMeshOptions(labels=tmp_path / "labels.npy", classes=tmp_path / "classes.txt"))
    assert set(sc2.instances) == {9} and sc2.instances[9].class_id == 1
    np.save(tmp_path / "short.npy", np.zeros(5))
    with pytest.raises(InputError, match="labels"):
        load_user_mesh(tmp_path / "room.ply", UserMeshOptions(labels=tmp_path / "short.npy"))


def test_user_obj_groups_and_gltf(tmp_path):
    V, F, inst = _room_mesh()
    lines = ["mtllib room.mtl"] + [f"v {x} {y} {z}" for x, y, z in V]
    names = {1: "floor", 2: "walls", 3: "sofa_1"}
    for g in (1, 2, 3):
        lines.append(f"o {names[g]}")
        lines.append("usemtl red" if g == 3 else "usemtl grey")
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F[inst == g]]
    (tmp_path / "room.obj").write_text("\n".join(lines) + "\n")
    (tmp_path / "room.mtl").write_text("newmtl red\nKd 0.8 0.1 0.1\nnewmtl grey\nKd 0.5 0.5 0.5\n")
    sc = load_user_mesh(tmp_path / "room.obj")
    cats = {i.category: i.class_id for i in sc.instances.values()}
    assert cats["couch"] == 1 and cats["floor"] == 0
    assert any(abs(m.rgb[0] - 0.8) < 0.05 for m in sc.materials)
    # glTF is y-up: rotate the room so that its up axis is +y, write it with Open3D, read it back.
    Vy = V @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float).T
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(Vy), o3d.utility.Vector3iVector(F))
    o3d.io.write_triangle_mesh(str(tmp_path / "room.gltf"), mesh)
    np.savetxt(tmp_path / "faces.txt", inst, fmt="%d")
    (tmp_path / "cls.json").write_text(json.dumps({"instances": [{"id": 3, "category": "sofa"}]}))
    sg = load_user_mesh(tmp_path / "room.gltf", UserMeshOptions(labels=tmp_path / "faces.txt", classes=tmp_path / "cls.json"))
    np.testing.assert_allclose(sg.vertices.min(0), [0, 0, 0], atol=1e-5)
    np.testing.assert_allclose(sg.vertices.max(0), [4, 3, 2.5], atol=1e-5)
    assert sg.instances[3].class_id == 1


def test_canonical_class_synonyms():
    assert canonical_class("Sofa") == "couch"
    assert canonical_class("potted_plant") == "potted plant"
    assert canonical_class("tvmonitor") == "tv"
    assert canonical_class("diningtable_2") == "dining table"
    assert canonical_class("chair") is None


def test_mild_family_is_the_source_scene_under_target_light_camera_and_noise():
    src, mild, tgt = generate_apartment(7, "source"), generate_apartment(7, "mild"), generate_apartment(7, "target")
    # same geometry, furniture and materials as the source scene of the seed ...
    np.testing.assert_array_equal(mild.vertices, src.vertices)
    np.testing.assert_array_equal(mild.tri_instance, src.tri_instance)
    assert [m.to_dict() for m in mild.materials] == [m.to_dict() for m in src.materials]
    assert {k: v.category for k, v in mild.instances.items()} == {k: v.category for k, v in src.instances.items()}
    # ... seen under the target family's light, camera and sensor noise
    assert mild.lighting == tgt.lighting and mild.lighting != src.lighting
    assert mild.camera == tgt.camera and mild.camera != src.camera
    assert mild.depth_noise == tgt.depth_noise and mild.color_noise == tgt.color_noise
    assert mild.meta["style"] == "mild"
