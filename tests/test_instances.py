"""3D instances on a known scene: count, classes, geometry; reconciliation of view-dependent noise."""

from __future__ import annotations

import numpy as np
import pytest

from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.mapping.config import MapConfig
from lookaround_cli.mapping.instances import extract_instances, label_components
from lookaround_cli.mapping.noise import BoxScene, ViewDependentNoise, detections_from_instances, look_at
from lookaround_cli.mapping.voxel_map import (PROB_SCALE, SemanticVoxelMap, VoxelObservation, mask_points, pack_keys,
                                              world_points)

K = 6
INTR = Intrinsics(200.0, 200.0, 159.5, 119.5, 320, 240)
# Five boxes on a floor, faces off the 5 cm grid (a face on a voxel boundary splits by rounding).
_LO = np.array([[1.0, 0.5, 0.0], [-1.6, 0.4, 0.0], [-0.5, -1.7, 0.0], [0.8, -1.3, 0.0], [-0.3, 0.9, 0.0]]) + 0.013
_HI = np.array([[1.8, 1.2, 0.5], [-0.9, 1.4, 0.8], [0.4, -1.2, 1.0], [1.3, -0.7, 0.4], [0.2, 1.6, 0.7]]) + 0.013
SCENE = BoxScene(_LO, _HI, [1, 3, 5, 6, 2], floor_z=0.013)


@pytest.fixture(scope="module")
def views() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """24 posed renders (depth, instance ids, T_world_cam) on two rings around the scene."""
    out = []
    for r, h, n, phase in ((3.0, 1.3, 12, 0.0), (4.2, 2.0, 12, 0.26)):
        for a in np.linspace(0, 2 * np.pi, n, endpoint=False) + phase:
            T = look_at([r * np.cos(a), r * np.sin(a), h], [0, 0, 0.4])
            depth, inst = SCENE.render(INTR, T)
            out.append((depth, inst, T))
    return out


def _box_of(points: np.ndarray, margin: float = 0.1) -> np.ndarray:
    """Index of the box containing each point (-1 if none)."""
    inside = np.all((points[:, None] >= _LO[None] - margin) & (points[:, None] <= _HI[None] + margin), axis=2)
    return np.where(inside.any(axis=1), inside.argmax(axis=1), -1)


def test_ground_truth_masks_give_one_instance_per_object(views) -> None:
    vmap = SemanticVoxelMap(K)
    for depth, inst, T in views:
        dets, _ = detections_from_instances(inst, SCENE.instance_classes, K, 0.9, min_pixels=50)
        vmap.add_frame(depth, INTR, T, dets)
    inst = extract_instances(vmap)
    assert len(inst) == len(SCENE.classes)
    box = _box_of(inst.centroid)
    assert sorted(box.tolist()) == list(range(len(SCENE.classes)))
    assert np.array_equal(inst.classes, SCENE.classes[box])
    # The boxes' observed surfaces (all but the bottom) fill their AABB to within 2 voxels
    # (erosion trims a few edge pixels; a face lies inside its boundary voxel).
    assert np.all(np.abs(inst.aabb_min - _LO[box]) <= 0.1 + 1e-9)
    assert np.all(np.abs(inst.aabb_max - _HI[box]) <= 0.1 + 1e-9)
    centre = (_LO[box] + _HI[box]) / 2
    assert np.all(np.abs(inst.centroid[:, :2] - centre[:, :2]) < 0.1)
    assert np.all((inst.centroid[:, 2] > _LO[box, 2]) & (inst.centroid[:, 2] < _HI[box, 2]))
    np.testing.assert_allclose(inst.mean_probs[np.arange(len(inst)), inst.classes], 0.9, atol=1e-6)
    assert inst.obs_count.sum() == vmap.voxels().counts[vmap.voxel_classes() > 0].sum()
    assert inst.offsets[-1] == inst.voxel_keys.size == inst.voxel_count.sum()
    # Instance lookup of every voxel key gives its own instance.
    assert np.array_equal(inst.instance_of(inst.voxel_keys), inst.voxel_instance())


def test_sparse_labelling_matches_cc3d(views) -> None:
    noise = ViewDependentNoise(K, seed=2)
    vmap = SemanticVoxelMap(K)
    for f, (depth, inst, T) in enumerate(views[:12]):
        vmap.add_frame(depth, INTR, T, noise(inst, SCENE.instance_classes, depth, INTR, T, f)[0])
    dense = extract_instances(vmap, min_voxels=1)
    sparse = extract_instances(vmap, min_voxels=1, max_dense_cells=0)
    assert len(dense) > len(SCENE.classes)  # the noise splits some objects
    for name in ("classes", "voxel_count", "obs_count", "voxel_keys", "offsets", "aabb_min", "aabb_max"):
        assert np.array_equal(getattr(dense, name), getattr(sparse, name)), name
    np.testing.assert_allclose(dense.mean_probs, sparse.mean_probs)


def _obs(ijk: list[tuple[int, int, int]], probs: list[list[float]], counts: list[int]) -> VoxelObservation:
    keys = pack_keys(np.array(ijk))
    order = np.argsort(keys)
    p = np.array(probs, np.float64) * np.array(counts)[:, None]
    return VoxelObservation(keys[order], np.rint(p * PROB_SCALE).astype(np.int64)[order],
                            np.array(counts, np.int64)[order], np.array(probs, np.float32)[order])


def test_26_connectivity_classes_and_min_size() -> None:
    a, b = [0.1, 0.9, 0.0], [0.1, 0.0, 0.9]
    vmap = SemanticVoxelMap(2, MapConfig(min_instance_voxels=2))
    vmap.add_observation(_obs(
        [(0, 0, 0), (1, 1, 1), (2, 2, 2),  # class 1 touching only at corners: one 26-component
         (3, 2, 2), (4, 2, 2),  # class 2, face-adjacent to the class-1 run: a separate instance
         (10, 10, 10)],  # an isolated class-1 voxel: under min size, dropped
        [a, a, a, b, b, a], [1, 3, 1, 2, 2, 1]))
    inst = extract_instances(vmap)
    assert inst.classes.tolist() == [1, 2]
    assert inst.voxel_count.tolist() == [3, 2]
    assert inst.obs_count.tolist() == [5, 4]
    # Mean of observations: (1*a + 3*a + 1*a) / 5 = a.
    np.testing.assert_allclose(inst.mean_probs, [a, b], atol=1e-9)
    np.testing.assert_allclose(inst.aabb_min[0], [0, 0, 0])
    np.testing.assert_allclose(inst.aabb_max[0], [0.15, 0.15, 0.15])
    np.testing.assert_allclose(inst.centroid[1], [0.2, 0.125, 0.125])  # centres x 0.175, 0.225
    assert len(extract_instances(vmap, min_voxels=1)) == 3
    assert label_components(np.zeros(0, np.int64), np.zeros(0, np.int64)).size == 0


def test_instance_mean_weights_observations() -> None:
    vmap = SemanticVoxelMap(2, MapConfig(min_instance_voxels=1))
    vmap.add_observation(_obs([(0, 0, 0), (1, 0, 0)], [[0.2, 0.8, 0.0], [0.0, 0.5, 0.5]], [1, 3]))
    inst = extract_instances(vmap, rule="mean")
    # (1 * [0.2, 0.8, 0] + 3 * [0, 0.5, 0.5]) / 4
    np.testing.assert_allclose(inst.mean_probs[0], [0.05, 0.575, 0.375], atol=1e-9)
    assert inst.obs_count.tolist() == [4]


def _agreement(vmap: SemanticVoxelMap, rule: str, views, noise: ViewDependentNoise) -> tuple[float, float]:
    """Per-detection label accuracy: raw noisy label vs the reconciled label.

    The reconciled label of a detection is the majority class of the instances its (eroded,
    cleaned) mask pixels fall into, i.e. the class the map's pseudo-label would give that view.
    """
    inst = extract_instances(vmap, rule=rule)
    raw, rec = [], []
    for f, (depth, ids_img, T) in enumerate(views):
        dets, ids, _ = noise(ids_img, SCENE.instance_classes, depth, INTR, T, f)
        pix, det, z = mask_points(depth, INTR, dets, vmap.config)
        keys = pack_keys(np.floor(world_points(pix, z, INTR, T) / vmap.voxel_size).astype(np.int64))
        owner = inst.instance_of(keys)
        for n in range(len(dets)):
            truth = SCENE.instance_classes[ids[n]]
            raw.append(dets.labels[n] == truth)
            hit = owner[(det == n) & (owner >= 0)]
            rec.append(hit.size > 0 and np.bincount(inst.classes[hit]).argmax() == truth)
    return float(np.mean(raw)), float(np.mean(rec))


def test_view_dependent_noise_is_reconciled(views) -> None:
    results = {}
    for seed in (0, 1):
        noise = ViewDependentNoise(K, wrong_fraction=0.3, seed=seed)
        frames = [(d, INTR, T, noise(i, SCENE.instance_classes, d, INTR, T, f)[0]) for f, (d, i, T) in enumerate(views)]
        vmap = SemanticVoxelMap.build(frames, K)
        for rule in ("max", "mean"):
            results[(seed, rule)] = _agreement(vmap, rule, views, noise)
    raw = np.mean([r[0] for r in results.values()])
    rec_max = np.mean([results[(s, "max")][1] for s in (0, 1)])
    rec_mean = np.mean([results[(s, "mean")][1] for s in (0, 1)])
    print(f"\nview-dependent noise (wrong_fraction 0.3, 24 views, 2 seeds): raw {raw:.3f}, "
          f"reconciled max rule {rec_max:.3f}, mean rule {rec_mean:.3f}")
    # Measured: raw 0.68, max 0.91, mean 0.76 (see the report); margins leave room for noise.
    assert raw < 0.8
    assert rec_max > raw + 0.15
    assert rec_mean > raw + 0.03
