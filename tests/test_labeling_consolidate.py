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
