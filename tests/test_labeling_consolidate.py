"""Co-detection merge: pieces of one object merge, distinct touching objects stay apart."""

from __future__ import annotations

import numpy as np

from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.labeling.consolidate import CoDetections, codetection_groups, merge_instances, touching_pairs
from lookaround_cli.mapping.instances import extract_instances
from lookaround_cli.mapping.noise import BoxScene, ViewDependentNoise, detections_from_instances, look_at
from lookaround_cli.mapping.voxel_map import SemanticVoxelMap

INTR = Intrinsics.from_hfov(np.deg2rad(70), 320, 240)
# A table with a tv on it, a plant against its side and a couch touching it.
SCENE = BoxScene([[0, 0, 0], [0.3, 0.3, 0.75], [1.0, 0.1, 0], [-0.8, 0, 0]],
                 [[1.0, 0.8, 0.75], [0.6, 0.5, 1.1], [1.3, 0.4, 0.9], [0, 0.8, 0.6]], [6, 5, 2, 1])


def _build(noisy: bool):
    vmap = SemanticVoxelMap(6)
    cd = CoDetections(vmap.config)
    noise = ViewDependentNoise(6, seed=3)
    for k, a in enumerate(np.linspace(0, 2 * np.pi, 24, endpoint=False)):
        T = look_at([0.3 + 3 * np.cos(a), 0.4 + 3 * np.sin(a), 1.5], [0.3, 0.4, 0.5])
        depth, inst = SCENE.render(INTR, T)
        if noisy:
            dets, _, _ = noise(inst, SCENE.instance_classes, depth, INTR, T, k)
        else:
            dets, _ = detections_from_instances(inst, SCENE.instance_classes, 6)
        vmap.add_frame(depth, INTR, T, dets)
        cd.add_frame(depth, INTR, T, dets)
    return vmap, extract_instances(vmap), cd


def _box_of(inst) -> np.ndarray:
    """(U,) index of the scene box holding most of each instance's voxels, and that fraction."""
    c = inst.voxel_centres()
    lo, hi = SCENE.lo - 0.05, SCENE.hi + 0.05
    inside = np.all((c[:, None] >= lo[None]) & (c[:, None] <= hi[None]), axis=2)
    owner = np.where(inside.any(axis=1), np.argmax(inside, axis=1), -1)
    vi = inst.voxel_instance()
    frac = []
    for u in range(len(inst)):
        o = owner[vi == u]
        frac.append(np.bincount(o[o >= 0], minlength=4).max() / o.size)
    return np.array(frac)


def test_touching_distinct_objects_stay_apart() -> None:
    vmap, inst, cd = _build(noisy=False)
    assert len(inst) == 4
    assert len(touching_pairs(inst)) >= 3
    g = codetection_groups(inst, *cd.arrays())
    assert g.merges == 0 and np.array_equal(g.groups, np.arange(4))
    assert merge_instances(vmap, inst, g.groups) is inst


def test_pieces_of_noisy_objects_merge_into_one_instance_each() -> None:
    vmap, inst, cd = _build(noisy=True)
    g = codetection_groups(inst, *cd.arrays())
    merged = merge_instances(vmap, inst, g.groups)
    assert g.merges >= 2 and len(merged) == len(inst) - g.merges
    assert np.all(_box_of(merged) > 0.85)  # no instance spans two objects (contact-layer voxels count for both)
    big = merged.voxel_count >= 100
    assert big.sum() == 4  # one substantial instance per object
    # The merged instance's probabilities are the mean of all its observations.
    v = vmap.voxels()
    u = int(np.argmax(merged.voxel_count))
    rows = vmap.lookup(merged.keys_of(u))
    expect = v.prob_sum[rows].sum(axis=0) / v.counts[rows].sum()
    np.testing.assert_allclose(merged.mean_probs[u], expect, rtol=1e-9)
    assert merged.classes[u] == int(np.argmax(expect[1:]) + 1)
    assert np.all(np.diff(merged.offsets) == merged.voxel_count)


def _two_halves(include_background: bool, rule: str = "mean"):
    """A map of two touching 2x2x2 blocks, each voxel seen once: block A [0.45 bg, 0.55 class 1],
    block B [0.45 bg, 0.55 class 2]; merged, background has the highest mean (0.45 vs 0.275)."""
    from lookaround_cli.mapping.config import MapConfig
    from lookaround_cli.mapping.voxel_map import VoxelObservation, pack_keys, quantise_probs

    cfg = MapConfig(min_instance_voxels=1, class_rule=rule, rule_includes_background=include_background)
    vmap = SemanticVoxelMap(2, cfg)
    ijk = np.array([(i, j, k) for i in range(4) for j in range(2) for k in range(2)], np.int64)
    keys = pack_keys(ijk)
    order = np.argsort(keys)
    probs = np.where((ijk[:, 0] < 2)[:, None], [0.45, 0.55, 0.0], [0.45, 0.0, 0.55])
    vmap.add_observation(VoxelObservation(keys[order], quantise_probs(probs[order]), np.ones(len(keys), np.int64),
                                          probs[order].astype(np.float32)))
    return vmap, extract_instances(vmap)


def test_merged_class_uses_the_map_class_rule_with_background() -> None:
    # Without background in the rule, the merge takes the best object class (the tie goes to class 1).
    vmap, inst = _two_halves(include_background=False)
    assert len(inst) == 2 and sorted(inst.classes.tolist()) == [1, 2]
    merged = merge_instances(vmap, inst, np.zeros(2, np.int64), "mean")
    assert merged.classes.tolist() == [1] and merged.voxel_count.tolist() == [16]
    np.testing.assert_allclose(merged.mean_probs, [[0.45, 0.275, 0.275]], atol=1e-9)
    # With it (the voxels still take their object class: 0.55 > 0.45), the merged instance is
    # background as a whole and is no instance (it used to keep class 1, ignoring the setting).
    vmap, inst = _two_halves(include_background=True)
    assert sorted(inst.classes.tolist()) == [1, 2]
    assert len(merge_instances(vmap, inst, np.zeros(2, np.int64), "mean")) == 0
    # The "max" rule: each class's best single probability (0.55) beats background's (0.45).
    assert merge_instances(vmap, inst, np.zeros(2, np.int64), "max").classes.tolist() == [1]
