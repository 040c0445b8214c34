"""Entropy, the top-down disagreement map and the reward, against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.mapping.config import MapConfig
from lookaround_cli.mapping.disagreement import (disagreement_reward, entropy, instance_disagreement,
                                                 topdown_disagreement)
from lookaround_cli.mapping.instances import extract_instances
from lookaround_cli.mapping.noise import BoxScene, ViewDependentNoise, look_at
from lookaround_cli.mapping.voxel_map import PROB_SCALE, SemanticVoxelMap, VoxelObservation, pack_keys

# -(0.2 ln 0.2 + 0.5 ln 0.5 + 0.3 ln 0.3), by hand
S_A = 1.0296530140645737
S_B = np.log(2.0)


def test_entropy_hand_values() -> None:
    p = np.array([[1 / 3, 1 / 3, 1 / 3], [1.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.2, 0.5, 0.3], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(entropy(p), [np.log(3), 0.0, np.log(2), S_A, 0.0], atol=1e-12)
    np.testing.assert_allclose(entropy([2.0, 2.0]), np.log(2))  # renormalised


def _tiny_map() -> SemanticVoxelMap:
    """Instance A (class 1): voxels (0,0,0), (0,0,1) stacked in one column and (1,0,0);
    instance B (class 2): voxels (1,0,3), (2,0,3); B shares the column of cell x=1 with A."""
    ijk = np.array([(0, 0, 0), (0, 0, 1), (1, 0, 0), (1, 0, 3), (2, 0, 3)])
    probs = np.array([[0.2, 0.5, 0.3]] * 3 + [[0.5, 0.0, 0.5]] * 2)
    keys = pack_keys(ijk)
    order = np.argsort(keys)
    vmap = SemanticVoxelMap(2, MapConfig(min_instance_voxels=1))
    vmap.add_observation(VoxelObservation(keys[order], np.rint(probs * PROB_SCALE).astype(np.int64)[order],
                                          np.ones(5, np.int64), probs.astype(np.float32)[order]))
    return vmap


def test_topdown_map_hand_example() -> None:
    inst = extract_instances(_tiny_map())
    assert inst.classes.tolist() == [1, 2]
    s = instance_disagreement(inst)
    np.testing.assert_allclose(s, [S_A, S_B], atol=1e-9)
    grid = topdown_disagreement(inst, cell=0.05)
    np.testing.assert_allclose(grid.origin, [0.0, 0.0])
    assert grid.shape == (1, 3)
    # Cell x=0: A once (not once per stacked voxel); x=1: A + B; x=2: B.
    np.testing.assert_allclose(grid.values, [[S_A, S_A + S_B, S_B]], atol=1e-9)
    np.testing.assert_allclose(grid.total(), 2 * S_A + 2 * S_B, atol=1e-9)
    np.testing.assert_allclose(disagreement_reward(inst), 2 * S_A + 2 * S_B, atol=1e-9)


def test_topdown_map_cells_scores_and_window() -> None:
    inst = extract_instances(_tiny_map())
    # A 10 cm cell holds voxels x=0,1 in one cell and x=2 in the next.
    coarse = topdown_disagreement(inst, scores=np.array([1.0, 10.0]), cell=0.1)
    np.testing.assert_allclose(coarse.values, [[11.0, 10.0]])
    # An explicit window one cell to the right and wider: cells left of it are dropped.
    win = topdown_disagreement(inst, scores=np.array([1.0, 10.0]), cell=0.05, origin=(0.05, -0.05), shape=(3, 4))
    np.testing.assert_allclose(win.values[1], [11.0, 10.0, 0.0, 0.0])
    assert win.values[0].sum() == 0 and win.values[2].sum() == 0 and win.total() == 21.0
    ix, iy, inside = win.cell_index(np.array([[0.06, 0.01], [-1.0, 0.0]]))
    assert (ix[0], iy[0], inside.tolist()) == (0, 1, [True, False])
    with pytest.raises(ValueError):
        topdown_disagreement(inst, scores=np.ones(3))


def test_empty_map_has_zero_reward() -> None:
    inst = extract_instances(SemanticVoxelMap(3))
    assert len(inst) == 0 and disagreement_reward(inst) == 0.0
    assert topdown_disagreement(inst).shape == (0, 0)


def test_noise_raises_disagreement_and_is_deterministic() -> None:
    scene = BoxScene([[0.513, -0.487, 0.0]], [[1.313, 0.313, 0.713]], [2], floor_z=-0.013)
    intr = Intrinsics(120.0, 120.0, 79.5, 59.5, 160, 120)
    noise = ViewDependentNoise(3, wrong_fraction=0.4, seed=5)
    clean_map, noisy_map, bad_views = SemanticVoxelMap(3), SemanticVoxelMap(3), []
    for f, a in enumerate(np.linspace(0, 2 * np.pi, 10, endpoint=False)):
        T = look_at([0.9 + 2.5 * np.cos(a), 2.5 * np.sin(a), 1.5], [0.9, 0.0, 0.3])
        depth, ids = scene.render(intr, T)
        dets, inst_ids, bad = noise(ids, scene.instance_classes, depth, intr, T, f)
        again, _, _ = noise(ids, scene.instance_classes, depth, intr, T, f)
        assert np.array_equal(dets.class_probs, again.class_probs)
        np.testing.assert_allclose(dets.class_probs.sum(axis=1), 1.0, atol=1e-6)
        assert np.all(dets.labels[bad] != 2) and np.all(dets.labels[~bad] == 2)
        bad_views.extend(bad.tolist())
        noisy_map.add_frame(depth, intr, T, dets)
        clean = dets.select(~bad) if (~bad).any() else dets.select(np.zeros(len(dets), bool))
        clean_map.add_frame(depth, intr, T, clean)
    assert 0.1 < np.mean(bad_views) < 0.7
    s_noisy = instance_disagreement(extract_instances(noisy_map, rule="mean"))
    s_clean = instance_disagreement(extract_instances(clean_map, rule="mean"))
    # Views that disagree raise the entropy of the consistent probabilities.
    assert s_noisy.max() > s_clean.max()
