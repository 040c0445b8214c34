"""Projection of instances into frames: splats, occlusion test, membership lookup, RLE encoding."""

from __future__ import annotations

import numpy as np
import pytest

from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io import coco as coco_io
from lookaround_cli.labeling.projection import (RenderSet, VoxelLookup, _level_of, occlusion_test, project_frame,
                                                render_instances, render_zbuffer)
from lookaround_cli.labeling.rle import encode_counts, encode_counts_many, encode_label_image, label_image_rles
from lookaround_cli.mapping.instances import extract_instances
from lookaround_cli.mapping.noise import BoxScene, detections_from_instances, look_at
from lookaround_cli.mapping.voxel_map import SemanticVoxelMap, pack_keys

INTR = Intrinsics.from_hfov(np.deg2rad(70), 320, 240)


def _orbit(n: int, radius: float, centre=(0.0, 0.0), height: float = 1.4) -> list[np.ndarray]:
    out = []
    for a in np.linspace(0, 2 * np.pi, n, endpoint=False):
        eye = [centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), height]
        out.append(look_at(eye, [centre[0], centre[1], 0.4]))
    return out


def _map(scene: BoxScene, poses: list[np.ndarray]) -> SemanticVoxelMap:
    vmap = SemanticVoxelMap(6)
    for T in poses:
        depth, inst = scene.render(INTR, T)
        dets, _ = detections_from_instances(inst, scene.instance_classes, 6)
        vmap.add_frame(depth, INTR, T, dets)
    return vmap


# ------------------------------------------------------------------------------------- RLE


def test_label_image_rles_match_pycocotools() -> None:
    mask_api = pytest.importorskip("pycocotools.mask")
    rng = np.random.default_rng(0)
    lab = np.full((37, 53), -1, np.int32)
    lab[3:20, 5:30] = 2
    lab[10:37, 20:53] = 7
    lab[rng.random(lab.shape) < 0.05] = 3
    lab[0, :] = 9  # touches the top border: runs cross columns
    lab[-1, :] = 9
    ids = np.array([7, 2, 3, 9, 11])
    for i, r in zip(ids, label_image_rles(lab, ids)):
        ref = mask_api.encode(np.asfortranarray((lab == i).astype(np.uint8)))
        assert r["counts"] == ref["counts"].decode()
        assert r["size"] == [37, 53]
        assert np.array_equal(coco_io.rle_to_mask(r), lab == i)


def test_uint8_label_image_encodes_as_int32_one() -> None:
    """The uint8 path (table look-up of the wanted runs) gives the int32 path's RLEs, boxes and areas."""
    rng = np.random.default_rng(1)
    for shape in ((37, 53), (24, 31)):  # two sizes: the cached all-background string follows the size
        lab = rng.integers(0, 6, size=shape).astype(np.uint8)
        lab[:, :4] = 0
        ids = np.array([5, 1, 3, 9])  # 9 is absent
        got = encode_label_image(lab, ids)
        ref = encode_label_image(lab.astype(np.int32), ids)
        assert [r["counts"] for r in got[0]] == [r["counts"] for r in ref[0]]
        assert np.array_equal(got[1], ref[1]) and np.array_equal(got[2], ref[2])
        assert got[0][3] == {"size": list(shape), "counts": encode_counts(np.array([lab.size]))}
        for i, r in zip(ids, got[0]):
            assert np.array_equal(coco_io.rle_to_mask(r), lab == i)


def test_encode_counts_large_values() -> None:
    counts = np.array([0, 5, 100000, 3, 2**20, 7, 1])
    assert encode_counts(counts) == coco_io._encode_counts(counts.tolist())


def test_encode_counts_many_equals_one_at_a_time() -> None:
    rng = np.random.default_rng(3)
    many = [np.array([307200]), np.array([0, 5]), np.array([4, 1, 9]), np.array([0, 5, 100000, 3, 2**20, 7, 1]),
            rng.integers(0, 5000, size=200)]
    got = encode_counts_many(many)
    assert got == [coco_io._encode_counts(c.tolist()) for c in many]
    assert encode_counts_many([]) == []


# --------------------------------------------------------------------------------- splats


def test_zbuffer_ranks_equal_brute_force_min_of_splat_keys(monkeypatch: pytest.MonkeyPatch) -> None:
    """The rank z-buffer (any rank dtype) gives every pixel the smallest key of the splats covering it."""
    import lookaround_cli.labeling.projection as proj
    from lookaround_cli.mapping.instances import Instances

    intr = Intrinsics(60.0, 60.0, 31.5, 23.5, 64, 48)
    rng = np.random.default_rng(5)
    ijk = np.unique(rng.integers([-25, -18, 30], [25, 18, 45], size=(800, 3)), axis=0)  # 1.5-2.25 m ahead
    keys = pack_keys(ijk)
    order = np.argsort(keys)
    ijk, keys = ijk[order], keys[order]
    owner = rng.integers(0, 3, size=keys.size)
    grp = np.argsort(owner, kind="stable")  # voxels grouped by instance, as Instances holds them
    ijk, keys, owner = ijk[grp], keys[grp], owner[grp]
    vs = 0.05
    centres = (ijk + 0.5) * vs
    offsets = np.searchsorted(owner, np.arange(4))
    lo = np.stack([centres[owner == u].min(0) - vs / 2 for u in range(3)])
    hi = np.stack([centres[owner == u].max(0) + vs / 2 for u in range(3)])
    inst = Instances(np.ones(3, np.int64), np.tile([0.0, 1.0], (3, 1)), np.ones(3, np.int64), np.bincount(owner),
                     lo, hi, (lo + hi) / 2, keys, offsets, vs)
    rs = RenderSet.from_instances(inst, membership_dilation=None)
    # brute force: every voxel a (2 * level + 1)-square of its key; the smallest key wins
    z = centres[:, 2]
    u = np.rint(centres[:, 0] / z * intr.fx + intr.cx).astype(int)
    v = np.rint(centres[:, 1] / z * intr.fy + intr.cy).astype(int)
    h = _level_of(np.maximum(np.ceil((intr.fx * vs / z - 1) / 2), 0).astype(int))
    assert h.max() < 8  # one full-resolution scale: footprints are exact squares
    key = np.rint(z / proj.Z_QUANTUM) * 2.0**proj.ID_BITS + owner
    ref = np.full((intr.height, intr.width), proj.EMPTY_KEY)
    for k in range(len(key)):
        y0, y1, x0, x1 = (max(int(c), 0) for c in (v[k] - h[k], v[k] + h[k] + 1, u[k] - h[k], u[k] + h[k] + 1))
        ref[y0:y1, x0:x1] = np.minimum(ref[y0:y1, x0:x1], key[k])
    assert (ref < proj.EMPTY_KEY).mean() > 0.3
    for dtype in (np.uint16, np.float32, np.float64):
        monkeypatch.setattr(proj, "_rank_dtype", lambda n, d=dtype: d)
        zb = proj.render_zbuffer(rs, intr, np.eye(4))
        assert zb.ranks.dtype == dtype
        assert np.array_equal(zb.key_image(), ref)
        assert zb.instances.tolist() == [0, 1, 2]


def test_level_rounding_bounds() -> None:
    h = np.arange(0, 400)
    lev = _level_of(h)
    assert np.all(lev >= h) and np.all(lev <= np.ceil(h * 1.125) + 1)
    assert np.array_equal(lev[:16], h[:16])
    assert np.unique(lev[16:31]).size == 8  # eight levels per octave


def test_single_voxel_footprint_is_its_projected_size() -> None:
    intr = Intrinsics(100.0, 100.0, 49.5, 49.5, 100, 100)
    vmap = SemanticVoxelMap(1)
    # One voxel at the centre of the view, 1 m ahead: side 100 * 0.05 / 1 = 5 px.
    from lookaround_cli.mapping.instances import Instances

    keys = pack_keys(np.array([[0, 0, 20]]))
    inst = Instances(np.array([1]), np.array([[0.0, 1.0]]), np.array([1]), np.array([1]), np.array([[0, 0, 1.0]]),
                     np.array([[0.05, 0.05, 1.05]]), np.array([[0.025, 0.025, 1.025]]), keys, np.array([0, 1]), 0.05)
    rs = RenderSet.from_instances(inst)
    lab, z = render_instances(rs, intr, np.eye(4))
    ys, xs = np.nonzero(lab == 0)
    assert xs.max() - xs.min() + 1 == 5 and ys.max() - ys.min() + 1 == 5
    np.testing.assert_allclose(z[lab == 0], 1.025, atol=1e-4)
    del vmap


def test_lookup_dense_equals_sparse() -> None:
    rng = np.random.default_rng(1)
    ijk = np.unique(rng.integers(-30, 30, size=(400, 3)), axis=0)
    keys = np.sort(pack_keys(ijk))
    inst = rng.integers(0, 5, size=keys.size)
    dense = VoxelLookup(keys, inst, dilation=1)
    sparse = VoxelLookup(keys, inst, dilation=1, max_dense_cells=0)
    assert dense.dense is not None and sparse.dense is None
    q = rng.integers(-35, 35, size=(5000, 3))
    assert np.array_equal(dense.query(q), sparse.query(q))
    # image queries: int32 and uint8 (instance + 1) answers agree, dense and sparse
    intr = Intrinsics(40.0, 40.0, 31.5, 23.5, 64, 48)
    T = look_at([2.5, 0.3, 0.4], [0.0, 0.0, 0.0])
    depth = rng.uniform(1.0, 4.0, (48, 64)).astype(np.float32)
    mask = rng.random((48, 64)) < 0.9
    ref = dense.query_image(depth, 0, 0, intr, T, 0.05, mask)
    assert (ref >= 0).sum() > 20
    for lk in (dense, sparse):
        assert np.array_equal(lk.query_image(depth, 0, 0, intr, T, 0.05, mask), ref)
        assert np.array_equal(lk.query_image_u8(depth, 0, 0, intr, T, 0.05, mask).astype(np.int32) - 1, ref)
    exact = VoxelLookup(keys, inst, dilation=0)
    got = exact.query(ijk)
    order = np.argsort(pack_keys(ijk))
    assert np.array_equal(got[order], inst)  # own voxels map to their instance


# ------------------------------------------------------------------------------ projection


def test_projection_matches_ground_truth_masks() -> None:
    scene = BoxScene([[-0.6, -0.4, 0], [0.6, 0.3, 0]], [[0.2, 0.4, 0.8], [1.1, 0.8, 0.5]], [1, 5])
    poses = _orbit(16, 3.2)
    rs = RenderSet.from_instances(extract_instances(_map(scene, poses)))
    ious = []
    for T in poses[::3]:
        depth, inst = scene.render(INTR, T)
        fp = project_frame(rs, depth, INTR, T, min_area=25)
        for u in fp.ids:
            m = fp.labels == u
            g = np.bincount(inst[m]).argmax()
            gm = inst == g
            ious.append((m & gm).sum() / (m | gm).sum())
        for j, u in enumerate(fp.ids):  # tight boxes and areas
            ys, xs = np.nonzero(fp.labels == u)
            assert fp.areas[j] == xs.size
            assert list(fp.boxes[j]) == [xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1]
    assert min(ious) > 0.8 and np.mean(ious) > 0.92, ious


def test_occluded_object_gets_no_label_where_hidden() -> None:
    # A low box in front of a taller one, seen along +x: the lower part of the tall box is hidden.
    scene = BoxScene([[0.0, -0.5, 0], [1.2, -0.4, 0]], [[0.4, 0.5, 0.7], [1.6, 0.4, 1.4]], [1, 5])
    poses = _orbit(16, 3.0, centre=(0.8, 0.0))
    rs = RenderSet.from_instances(extract_instances(_map(scene, poses)))
    T = look_at([-2.2, 0.0, 0.9], [0.8, 0.0, 0.4])
    depth, inst = scene.render(INTR, T)
    fp = project_frame(rs, depth, INTR, T, min_area=10)
    behind = [u for u in fp.ids if np.bincount(inst[fp.labels == u]).argmax() == 2]
    front = [u for u in fp.ids if np.bincount(inst[fp.labels == u]).argmax() == 1]
    assert front and behind
    hidden_region = inst == 1  # where the front box is what the camera sees
    lab_behind = fp.labels == behind[0]
    # Without the occlusion test the behind box's voxels would project onto the front box:
    from lookaround_cli.geometry.camera import project, transform_points

    pts = rs.centres[rs.instance == behind[0]]
    u, v, ok = project(transform_points(np.linalg.inv(T), pts), INTR)
    assert hidden_region[v[ok], u[ok]].sum() > 50
    assert (lab_behind & hidden_region).sum() == 0
    visible = inst == 2
    assert (lab_behind & visible).sum() / visible.sum() > 0.8


def test_nothing_in_view_and_min_area() -> None:
    scene = BoxScene([[0, 0, 0]], [[0.5, 0.5, 0.5]], [3])
    poses = _orbit(12, 2.5, centre=(0.25, 0.25))
    rs = RenderSet.from_instances(extract_instances(_map(scene, poses)))
    T = look_at([0.25, 5.0, 1.0], [0.25, 10.0, 1.0])  # looking away
    depth, _ = scene.render(INTR, T)
    assert len(project_frame(rs, depth, INTR, T, min_area=1)) == 0
    T = poses[0]
    depth, _ = scene.render(INTR, T)
    n = project_frame(rs, depth, INTR, T, min_area=1).areas[0]
    assert len(project_frame(rs, depth, INTR, T, min_area=n + 1)) == 0
    assert np.all(project_frame(rs, depth, INTR, T, min_area=n + 1).labels == -1)


# ------------------------------------------------------------------------------- real data


def test_real_recording_projection_is_consistent_with_back_projection(shared_data) -> None:
    """open3d_livingroom (real depth, real poses), depth segments as detections, each segment's class
    a function of where it lies: the instances projected back into the frames cover the pixels
    of the segments that built them."""
    import cv2

    from lookaround_cli.core.detections import FrameDetections, boxes_from_masks
    from lookaround_cli.mapping.noise import depth_segments

    root = shared_data / "open3d_livingroom"
    log = root / "test_scene" / "trajectory.log"
    if not log.is_file():
        pytest.skip("open3d_livingroom trajectory not found")
    poses = np.array(log.read_text().split(), float).reshape(-1, 19)[:, 3:].reshape(-1, 4, 4)
    intr = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480).scaled(0.5, 0.5)
    frames = []
    for i in range(0, 40, 5):
        raw = cv2.imread(str(root / "depth" / f"{i:05d}.png"), cv2.IMREAD_UNCHANGED)
        depth = cv2.resize(raw.astype(np.float32) / 1000.0, (320, 240), interpolation=cv2.INTER_NEAREST)
        seg = depth_segments(depth, min_area=400, max_segments=12)
        ids = np.arange(1, seg.max() + 1)
        masks = seg[None] == ids[:, None, None]
        labels = np.zeros(ids.size, np.int64)
        for n, m in enumerate(masks):
            v, u = np.nonzero(m)
            z = depth[v, u]
            p = np.median(np.stack([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z], 1), axis=0)
            c = np.floor((poses[i][:3, :3] @ p + poses[i][:3, 3]) / 1.5).astype(int)
            labels[n] = int(abs(c[0] * 7 + c[1] * 3 + c[2]) % 6) + 1
        probs = np.full((ids.size, 7), 0.05, np.float32)
        probs[np.arange(ids.size), labels] = 0.7
        frames.append((depth, poses[i], FrameDetections(masks, probs, probs[np.arange(ids.size), labels], labels,
                                                        boxes_from_masks(masks))))
    vmap = SemanticVoxelMap(6)
    for depth, T, dets in frames:
        vmap.add_frame(depth, intr, T, dets)
    rs = RenderSet.from_instances(extract_instances(vmap))
    covered = []
    for depth, T, dets in frames:
        fp = project_frame(rs, depth, intr, T, min_area=25)
        for m in dets.masks:
            inner = cv2.erode(m.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool) & (depth > 0.5)
            if inner.sum() < 500:
                continue
            covered.append((fp.labels[inner] >= 0).mean())
    assert len(covered) > 20
    assert np.median(covered) > 0.9 and np.mean(covered) > 0.8, (np.median(covered), np.mean(covered))
    # project_frame's uint8 fast path gives exactly the labels, ids, boxes, areas and RLEs of the
    # int32 reference (occlusion_test, min-area filter, RLEs of the int32 label image)
    for depth, T, _ in frames:
        holed = depth.copy()
        holed[::7, ::5] = 0  # missing depth, for invalid_depth "keep"
        for d, invalid in ((depth, "drop"), (holed, "keep")):
            fp = project_frame(rs, d, intr, T, min_area=25, invalid_depth=invalid)
            zb = render_zbuffer(rs, intr, T)
            lab = occlusion_test(zb, d, intr, T, rs.lookup, rs.voxel_size, 0.10, 0.02, invalid)
            counts = np.bincount(lab.reshape(-1) + 1, minlength=rs.num_instances + 1)[1:]
            ids = np.flatnonzero(counts >= 25)
            lab[~np.isin(lab, ids)] = -1
            rles, boxes, areas = encode_label_image(lab, ids)
            assert np.array_equal(fp.labels, lab) and np.array_equal(fp.ids, ids) and len(ids) > 0
            assert fp.rles == rles and np.array_equal(fp.boxes, boxes) and np.array_equal(fp.areas, areas)


def test_invalid_depth_drop_or_keep() -> None:
    scene = BoxScene([[0, 0, 0]], [[0.8, 0.8, 0.8]], [5])
    poses = _orbit(12, 2.8, centre=(0.4, 0.4))
    rs = RenderSet.from_instances(extract_instances(_map(scene, poses)))
    T = poses[0]
    depth, inst = scene.render(INTR, T)
    ys, xs = np.nonzero(inst == 1)
    cy, cx = int(ys.mean()), int(xs.mean())
    holed = depth.copy()
    holed[cy - 5:cy + 5, cx - 5:cx + 5] = 0  # e.g. a black screen the sensor misses
    drop = project_frame(rs, holed, INTR, T, min_area=10)
    keep = project_frame(rs, holed, INTR, T, min_area=10, invalid_depth="keep")
    hole = holed == 0
    assert (drop.labels[cy - 5:cy + 5, cx - 5:cx + 5] == -1).all()
    assert (keep.labels[cy - 5:cy + 5, cx - 5:cx + 5] == keep.ids[0]).all()
    assert np.array_equal(drop.labels[~hole], keep.labels[~hole])
