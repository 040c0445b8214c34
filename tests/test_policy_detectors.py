"""The checkpoint detector's score floor while exploring (issue 24): skip only what the map drops."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from lookaround_cli.policy.detectors import CheckpointDetections, raise_score_floor


def _stub(identity: bool, thresh: float = 0.05) -> SimpleNamespace:
    heads = SimpleNamespace(score_thresh=thresh)
    return SimpleNamespace(model=SimpleNamespace(roi_heads=heads), info=SimpleNamespace(class_map=SimpleNamespace(is_identity=identity)))


def test_floor_keeps_exactly_the_scores_the_map_keeps() -> None:
    det = _stub(identity=True)
    assert raise_score_floor(det, 0.5)
    floor = det.model.roi_heads.score_thresh
    # the model keeps scores > floor; the explorer keeps scores >= 0.5: the same float32 scores
    s = np.array([np.nextafter(np.float32(0.5), np.float32(0)), 0.5, np.nextafter(np.float32(0.5), np.float32(1)), 0.3, 0.9],
                 np.float32)
    assert np.array_equal(s > np.float32(floor), s >= np.float32(0.5))
    assert np.array_equal(s > floor, s >= 0.5)


def test_floor_left_alone_for_mapped_classes_higher_thresholds_and_zero() -> None:
    mapped = _stub(identity=False)
    assert not raise_score_floor(mapped, 0.5)
    assert mapped.model.roi_heads.score_thresh == 0.05  # task scores are sums of model scores there
    high = _stub(identity=True, thresh=0.7)
    assert not raise_score_floor(high, 0.5)
    assert high.model.roi_heads.score_thresh == 0.7
    zero = _stub(identity=True)
    assert not raise_score_floor(zero, 0.0)
    assert zero.model.roi_heads.score_thresh == 0.05


def test_from_detector_applies_the_floor() -> None:
    det = _stub(identity=True)
    src = CheckpointDetections.from_detector(det, "stub", min_score=0.5)
    assert src.detector is det and src.name == "stub"
    assert 0.4999 < det.model.roi_heads.score_thresh < 0.5
    plain = _stub(identity=True)
    CheckpointDetections.from_detector(plain, "stub")
    assert plain.model.roi_heads.score_thresh == 0.05


def test_floor_gives_the_same_detections_on_real_frames(shared_data) -> None:
    """The trained compact detector on living-room frames: with the floor, exactly the detections
    scoring >= 0.5 of the detector without it (masks, boxes, probabilities, features)."""
    import cv2

    from lookaround_cli.detection.config import InferenceConfig
    from lookaround_cli.detection.inference import Detector

    weights = Path(__file__).resolve().parents[1] / "data_samples" / "detector" / "compact_source.pt"
    files = sorted((shared_data / "open3d_livingroom" / "image").glob("*.jpg"))[:112:7]
    if not weights.is_file() or len(files) < 16:
        pytest.skip("needs data_samples/detector/compact_source.pt and the living-room images")
    images = [cv2.cvtColor(cv2.imread(str(f)), cv2.COLOR_BGR2RGB) for f in files]
    cfg = InferenceConfig(batch_size=1, threads=1, device="cpu", precision="fp32")
    plain = Detector.from_weights(weights, config=cfg)
    floored = Detector.from_weights(weights, config=cfg)
    assert raise_score_floor(floored, 0.5)
    kept = 0
    for im in images:
        a = plain([im])[0]
        a = a.select(a.scores >= 0.5)
        b = floored([im])[0]
        kept += len(b)
        assert len(a) == len(b)
        for name in ("masks", "boxes", "class_probs", "scores", "labels", "features"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert kept > 0  # some detections to compare


class _BatchingStandIn:
    """A deterministic detector with ``detect_many`` (as a checkpoint has): the stand-in's
    detections with fixed noise, recording the size of every pass."""

    def __init__(self, inner) -> None:
        self.inner, self.name, self.passes = inner, "batching-stand-in", []

    def detect(self, frame, view_id: int):
        self.passes.append(1)
        return self.inner.detect(frame, 0)

    def detect_many(self, frames):
        self.passes.append(len(frames))
        return [self.inner.detect(f, 0) for f in frames]


@pytest.mark.parametrize("cache_views", [0, 100, 3])
def test_batched_views_give_the_same_exploration(cache_views) -> None:
    """Explorer.detect_batch: a macro-step's views detected in passes of up to 4 give the voxel map,
    observations, cache counts and detector runs of one view at a time (3 views: the cache evicts
    views inside a batch)."""
    from dataclasses import replace

    from lookaround_cli.policy.baselines import FrontierGoals
    from lookaround_cli.policy.config import ExplorerConfig, ObservationConfig, SensorConfig
    from lookaround_cli.policy.detectors import ViewCache
    from lookaround_cli.policy.env import make_sim_explorer
    from lookaround_cli.policy.observation import ObservationBuilder
    from lookaround_cli.policy.scenes import parse_scenes

    (ref,) = parse_scenes(["plain:1@2"])
    scene = ref.load()
    cfg = ExplorerConfig(goal_interval=10, episode_steps=40, observation=ObservationConfig(size=64, cell_m=0.3))
    cfg = replace(cfg, detector=replace(cfg.detector, cache_xy_m=0.3, cache_yaw_deg=30.0))
    runs = {}
    for batch in (1, 4):
        cache = ViewCache(cache_views) if cache_views else None
        ex = make_sim_explorer(scene, ref.key, cfg, SensorConfig(width=64, height=48, seed=3), cache)
        det = _BatchingStandIn(ex.detector)
        ex.detector, ex.detect_batch = det, batch
        builder, picker, rng = ObservationBuilder(cfg.observation, cfg.occupancy.cell_m), FrontierGoals(), np.random.default_rng(0)
        ex.reset(seed=11)
        obs = []
        for _ in range(2):  # revisit: the second episode hits the cache
            ex.reset(seed=11)
            while not ex.done:
                ex.drive(picker.pick(ex.map.grid, ex.state.xy, rng))
                obs.append(builder.build(ex.map, ex.pose))
        snap = ex.map.voxels
        runs[batch] = (obs, snap, ex.timing.detector_runs, (cache.hits, cache.misses) if cache else None, det.passes)
    (o1, v1, n1, c1, p1), (o4, v4, n4, c4, p4) = runs[1], runs[4]
    assert max(p1) == 1 and max(p4) > 1  # batching really happened
    assert n1 == n4 > 0 and c1 == c4 and sum(p1) == sum(p4)
    assert len(o1) == len(o4) and all(np.array_equal(a, b) for a, b in zip(o1, o4))
    assert len(v1) == len(v4) > 0
    for name in ("_keys", "_fixed", "_count", "_max"):
        assert np.array_equal(getattr(v1, name)[: len(v1)], getattr(v4, name)[: len(v4)]), name
