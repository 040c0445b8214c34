"""Semantic voxel map: back-projection, accumulation rules, incremental == batch, real data."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from lookaround_cli.core.detections import FrameDetections, boxes_from_masks
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.mapping.config import MapConfig
from lookaround_cli.mapping.noise import BoxScene, ViewDependentNoise, depth_segments, detections_from_instances, look_at
from lookaround_cli.mapping.voxel_map import (SemanticVoxelMap, VoxelObservation, classify_voxels, mask_points,
                                              observe_frame, pack_keys, unpack_keys, voxel_centres, world_points)

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
NO_FILTER = MapConfig(erosion_kernel=0, outlier_mad_k=None)


def _one_det(mask: np.ndarray, probs: list[float]) -> FrameDetections:
    p = np.asarray([probs], np.float32)
    label = int(np.argmax(p[0, 1:]) + 1)
    return FrameDetections(mask[None], p, p[:, label], [label])


def _arrays(vmap: SemanticVoxelMap) -> tuple[np.ndarray, ...]:
    v = vmap.voxels()
    return v.keys, v.prob_fixed, v.counts, v.prob_max


# ----------------------------------------------------------------------------------- keys


def test_pack_unpack_roundtrip_and_order() -> None:
    rng = np.random.default_rng(0)
    ijk = rng.integers(-(2**20), 2**20, size=(1000, 3))
    keys = pack_keys(ijk)
    assert np.array_equal(unpack_keys(keys), ijk)
    lex = np.lexsort((ijk[:, 2], ijk[:, 1], ijk[:, 0]))
    assert np.array_equal(np.argsort(keys, kind="stable"), lex)
    with pytest.raises(ValueError):
        pack_keys(np.array([[2**20, 0, 0]]))


# ------------------------------------------------------------------------ back-projection


def test_voxels_match_hand_back_projection() -> None:
    intr = Intrinsics(2.0, 2.0, 1.5, 1.5, 4, 4)
    depth = np.full((4, 4), 1.0, np.float32)
    T = np.eye(4)
    T[:3, 3] = [0.01, 0.02, 0.03]
    vmap = SemanticVoxelMap(2, replace(NO_FILTER, voxel_size=0.1))
    vmap.add_frame(depth, intr, T, _one_det(np.ones((4, 4), bool), [0.2, 0.7, 0.1]))
    # Hand: x = (u - 1.5) / 2, y = (v - 1.5) / 2, z = 1, plus the translation; floor(p / 0.1).
    u = np.arange(4)
    xs = np.floor(((u - 1.5) / 2 + 0.01) / 0.1).astype(int)
    ys = np.floor(((u - 1.5) / 2 + 0.02) / 0.1).astype(int)
    expect = {(x, y, 10) for x in xs for y in ys}
    assert set(map(tuple, vmap.voxels().ijk.tolist())) == expect
    v = vmap.voxels()
    assert np.all(v.counts == 1)  # one detection per voxel: counted once, whatever its pixels
    np.testing.assert_allclose(v.prob_mean, [[0.2, 0.7, 0.1]] * len(expect), atol=1e-7)
    np.testing.assert_allclose(v.centres, (v.ijk + 0.5) * 0.1)


def test_point_weighting_counts_pixels() -> None:
    intr = Intrinsics(2.0, 2.0, 1.5, 1.5, 4, 4)
    depth = np.full((4, 4), 1.0, np.float32)
    dets = _one_det(np.ones((4, 4), bool), [0.0, 1.0, 0.0])
    vmap = SemanticVoxelMap(2, replace(NO_FILTER, voxel_size=10.0, weighting="point"))
    T = np.eye(4)
    T[:3, 3] = 5.0
    vmap.add_frame(depth, intr, T, dets)
    assert len(vmap) == 1 and vmap.voxels().counts[0] == 16
    np.testing.assert_allclose(vmap.voxels().prob_sum[0], [0, 16, 0])


def test_fast_keys_agree_with_float64_back_projection() -> None:
    # Faces off the voxel grid: a face exactly on a voxel boundary splits by rounding noise.
    scene = BoxScene([[0.513, -0.487, 0.0]], [[1.513, 0.513, 1.013]], [1], floor_z=-0.013)
    intr = Intrinsics(200.0, 200.0, 159.5, 119.5, 320, 240)
    T = look_at([-1.3, -0.4, 1.7], [1.0, 0.0, 0.5])
    depth, inst = scene.render(intr, T)
    dets, _ = detections_from_instances(inst, scene.instance_classes, 1)
    cfg = MapConfig()
    obs = observe_frame(depth, intr, T, dets, cfg)
    pix, _, z = mask_points(depth, intr, dets, cfg)
    ref = np.unique(pack_keys(np.floor(world_points(pix, z, intr, T) / cfg.voxel_size).astype(np.int64)))
    # float32 vs float64 may move a point that lies within ~1e-6 voxel of a face; nothing else.
    assert len(np.setxor1d(obs.keys, ref)) <= max(2, len(ref) // 1000)


def test_erosion_range_and_outlier_rejection() -> None:
    intr = Intrinsics(20.0, 20.0, 19.5, 19.5, 40, 40)
    depth = np.full((40, 40), 2.0, np.float32)
    mask = np.zeros((40, 40), bool)
    mask[10:30, 10:30] = True
    rng = np.random.default_rng(0)
    bleed = rng.random((40, 40)) < 0.1
    depth[bleed] = 5.0  # mask pixels bleeding onto a far background
    depth[12, 12], depth[13, 13], depth[14, 14] = 0.3, 11.0, np.nan  # out of range / invalid
    dets = _one_det(mask, [0.1, 0.9])
    pix, det, z = mask_points(depth, intr, dets, MapConfig())
    u, v = pix % 40, pix // 40
    assert u.min() >= 13 and u.max() <= 26 and v.min() >= 13 and v.max() <= 26  # 7x7 erosion
    assert np.all(z == 2.0)
    pix_raw, _, z_raw = mask_points(depth, intr, dets, NO_FILTER)
    assert pix_raw.size == 400 - 3 and (z_raw == 5.0).sum() == bleed[10:30, 10:30].sum() - (bleed[12, 12] + bleed[13, 13] + bleed[14, 14])


# -------------------------------------------------------------------------- class rules


def test_voxel_hit_by_two_classes_takes_max_rule() -> None:
    intr = Intrinsics(2.0, 2.0, 0.0, 0.0, 1, 1)
    depth = np.ones((1, 1), np.float32)
    m = np.ones((1, 1), bool)
    vmap = SemanticVoxelMap(2, NO_FILTER)
    for probs in ([0.1, 0.8, 0.1], [0.05, 0.05, 0.9], [0.1, 0.8, 0.1]):
        vmap.add_frame(depth, intr, np.eye(4), _one_det(m, probs))
    assert len(vmap) == 1
    v = vmap.voxels()
    np.testing.assert_allclose(v.prob_max[0], [0.1, 0.8, 0.9])
    np.testing.assert_allclose(v.prob_mean[0], [0.25 / 3, 1.65 / 3, 1.1 / 3], atol=1e-7)
    assert vmap.voxel_classes("max")[0] == 2  # highest single score: class 2 at 0.9
    assert vmap.voxel_classes("mean")[0] == 1  # argmax of the mean: class 1
    assert vmap.voxel_classes()[0] == 2  # the paper's rule is the default


def test_background_rule() -> None:
    pmax = np.array([[0.9, 0.1, 0.0], [1.0, 0.0, 0.0]], np.float32)
    assert classify_voxels(pmax, pmax, "max").tolist() == [1, 0]
    assert classify_voxels(pmax, pmax, "max", include_background=True).tolist() == [0, 0]


# -------------------------------------------------------------------- incremental == batch


def _noisy_frames(n: int = 8) -> list[tuple]:
    scene = BoxScene([[0.8, 0.4, 0.0], [-1.2, -0.2, 0.0]], [[1.4, 1.0, 0.6], [-0.6, 0.6, 0.9]], [1, 2])
    intr = Intrinsics(120.0, 120.0, 79.5, 59.5, 160, 120)
    noise = ViewDependentNoise(2, seed=3)
    frames = []
    for f, a in enumerate(np.linspace(0, 2 * np.pi, n, endpoint=False)):
        T = look_at([3 * np.cos(a), 3 * np.sin(a), 1.4], [0, 0, 0.4])
        depth, inst = scene.render(intr, T)
        frames.append((depth, intr, T, noise(inst, scene.instance_classes, depth, intr, T, f)[0]))
    return frames


def test_incremental_equals_batch_bit_identical() -> None:
    frames = _noisy_frames()
    inc = SemanticVoxelMap(2)
    for fr in frames:
        inc.add_frame(*fr)
    batch = SemanticVoxelMap.build(frames, 2)
    shuffled = SemanticVoxelMap(2)
    for i in np.random.default_rng(1).permutation(len(frames)):
        shuffled.add_frame(*frames[i])
    merged = SemanticVoxelMap.build(frames[:3], 2)
    merged.merge(SemanticVoxelMap.build(frames[3:], 2))
    ref = _arrays(inc)
    assert len(ref[0]) > 100
    for other in (batch, shuffled, merged):
        for a, b in zip(ref, _arrays(other)):
            assert a.dtype == b.dtype and np.array_equal(a, b)
    assert inc.frames_added == batch.frames_added == merged.frames_added == len(frames)


def test_key_index_survives_many_inserts() -> None:
    rng = np.random.default_rng(0)
    vmap = SemanticVoxelMap(1)
    truth: dict[int, int] = {}
    for _ in range(30):
        keys = np.unique(pack_keys(rng.integers(-50, 50, size=(500, 3))))
        vmap.add_observation(VoxelObservation(keys, np.zeros((keys.size, 2), np.int64), np.ones(keys.size, np.int64),
                                              np.zeros((keys.size, 2), np.float32)))
        for k in keys.tolist():
            truth[k] = truth.get(k, 0) + 1
    v = vmap.voxels()
    assert v.keys.tolist() == sorted(truth) and v.counts.tolist() == [truth[k] for k in sorted(truth)]
    assert np.array_equal(vmap.lookup(v.keys[::7]), np.arange(0, len(v), 7))


def test_save_load_roundtrip(tmp_path: Path) -> None:
    frames = _noisy_frames(4)
    vmap = SemanticVoxelMap.build(frames, 2, MapConfig(class_rule="mean"))
    vmap.save(tmp_path / "map.npz")
    back = SemanticVoxelMap.load(tmp_path / "map.npz")
    assert back.config == vmap.config and back.frames_added == 4
    for a, b in zip(_arrays(vmap), _arrays(back)):
        assert np.array_equal(a, b)


def test_bad_inputs_raise() -> None:
    intr = Intrinsics(2.0, 2.0, 1.5, 1.5, 4, 4)
    depth = np.ones((4, 4), np.float32)
    vmap = SemanticVoxelMap(3)
    with pytest.raises(ValueError, match="class columns"):
        vmap.add_frame(depth, intr, np.eye(4), _one_det(np.ones((4, 4), bool), [0.5, 0.5]))
    with pytest.raises(ValueError, match="depth shape"):
        vmap.add_frame(np.ones((3, 4), np.float32), intr, np.eye(4), FrameDetections.empty(3, 4, 3))
    with pytest.raises(ValueError, match="sum to 1"):
        FrameDetections(np.ones((1, 4, 4), bool), [[0.5, 0.6, 0, 0]], [0.6], [1])
    assert vmap.add_frame(depth, intr, np.eye(4), FrameDetections.empty(4, 4, 3)) == 0


def test_centres_of_keys() -> None:
    keys = pack_keys(np.array([[0, 0, 0], [-1, 2, 3]]))
    np.testing.assert_allclose(voxel_centres(keys, 0.05), [[0.025] * 3, [-0.025, 0.125, 0.175]])


# ---------------------------------------------------------------------------- real data


@pytest.fixture(scope="module")
def livingroom() -> Path:
    root = DATA / "open3d_livingroom"
    if not (root / "test_scene" / "trajectory.log").is_file():
        pytest.skip(f"real-data test needs {root} (the shared data folder is absent)")
    return root


def _read_log(path: Path) -> np.ndarray:
    """Open3D .log trajectory: per frame a line of 3 ints, then the 4x4 camera-to-world matrix."""
    vals = np.array(path.read_text().split(), float).reshape(-1, 19)
    return vals[:, 3:].reshape(-1, 4, 4)


def test_livingroom_map_is_geometrically_consistent(livingroom: Path) -> None:
    intr = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
    poses = _read_log(livingroom / "test_scene" / "trajectory.log")
    idx = list(range(0, 61, 6))  # 11 frames, ~0.5 m and ~37 degrees of motion
    frames_a, frames_b, frames_b_shifted = [], [], []
    for j, i in enumerate(idx):
        raw = cv2.imread(str(livingroom / "depth" / f"{i:05d}.png"), cv2.IMREAD_UNCHANGED)
        depth = raw.astype(np.float32) / 1000.0
        seg = depth_segments(depth)  # geometric "instances", all of class 1
        dets, _ = detections_from_instances(seg, np.ones(seg.max() + 1, np.int64), 1, 0.9, min_pixels=500)
        if j % 2 == 0:
            frames_a.append((depth, intr, poses[i], dets))
        else:
            frames_b.append((depth, intr, poses[i], dets))
            T = poses[i].copy()
            T[:3, 3] += [0.10, 0.0, 0.0]
            frames_b_shifted.append((depth, intr, T, dets))
    a = SemanticVoxelMap.build(frames_a, 1).voxels().keys
    b = SemanticVoxelMap.build(frames_b, 1).voxels().keys
    c = SemanticVoxelMap.build(frames_b_shifted, 1).voxels().keys
    overlap = np.intersect1d(a, b).size / b.size
    overlap_shifted = np.intersect1d(a, c).size / c.size
    # The same surfaces seen from the two interleaved subsets fall in the same 5 cm voxels
    # (measured 0.98); a 10 cm pose error breaks that (measured 0.57).
    assert b.size > 2000
    assert overlap > 0.9, overlap
    assert overlap_shifted < 0.75, overlap_shifted
    inc = SemanticVoxelMap(1)
    for fr in frames_a:
        inc.add_frame(*fr)
    assert np.array_equal(inc.voxels().keys, a)


def test_boxes_from_masks() -> None:
    m = np.zeros((2, 5, 6), bool)
    m[0, 1:3, 2:5] = True
    np.testing.assert_array_equal(boxes_from_masks(m), [[2, 1, 5, 3], [0, 0, 0, 0]])


def test_outer_sum_equals_broadcast_add_bitwise() -> None:
    from lookaround_cli.mapping.voxel_map import outer_sum

    rng = np.random.default_rng(5)
    row = (rng.standard_normal(641) * 37).astype(np.float32)
    col = (rng.standard_normal(479) * 11).astype(np.float32)
    out = np.full((479, 641), np.nan, np.float32)
    assert outer_sum(row, col, out) is out
    ref = np.add(row[None, :], col[:, None])
    assert ref.dtype == np.float32 and np.array_equal(out.view(np.int32), ref.view(np.int32))
