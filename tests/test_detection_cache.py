"""Detection cache: layout, reuse, resumption, key mismatch, per-frame access."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.detection.cache import DetectionCache, load_detections, run_detection
from lookaround_cli.detection.class_map import ClassMap
from lookaround_cli.detection.config import InferenceConfig, compact_config
from lookaround_cli.detection.inference import Detector, DetectorInfo
from lookaround_cli.detection.models import build_detector
from lookaround_cli.detection.synthetic import make_synthetic_dataset
from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.io.dataset import Dataset

torch.set_num_threads(1)


def _detector(score_thresh: float = 0.05, precision: str = "fp32") -> Detector:
    cfg = compact_config(min_size=96, max_size=128, box_detections_per_img=20)
    torch.manual_seed(0)
    model = build_detector(cfg)
    info = DetectorInfo(cfg, ClassMap.from_names(cfg.class_names, cfg.class_names), "0" * 64, "test")
    return Detector(model.eval(), info, InferenceConfig(batch_size=2, chunk_size=2, precision=precision,
                                                        score_thresh=score_thresh, device="cpu"))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return Dataset(make_synthetic_dataset(tmp_path_factory.mktemp("cache") / "ds", frames=5))


def test_cache_round_trip_reuse_and_resume(dataset):
    det = _detector()
    calls = []
    cache = run_detection(dataset, "rand", det, overwrite=True, progress=lambda d, t: calls.append((d, t)))
    assert cache.frames_run == 5 and calls[-1] == (5, 5)
    root = dataset.root / "detections" / "rand"
    assert sorted(p.name for p in (root / "chunks").iterdir()) == ["000000.npz", "000002.npz", "000004.npz"]
    meta = json.loads((root / "meta.json").read_text())
    assert meta["complete"] and meta["frame_count"] == 5 and meta["feature_dim"] == 256 and len(meta["key"]) == 16
    # the cache holds exactly what the detector returns
    direct = det([dataset.load_rgb(i) for i in range(3)])
    dets = load_detections(dataset, "rand")
    assert len(dets) == 5 and all(isinstance(d, FrameDetections) for d in dets)
    for a, b in zip(direct, dets):
        assert len(a) == len(b) > 0
        assert np.array_equal(a.masks, b.masks)
        np.testing.assert_array_equal(a.class_probs, b.class_probs)
        np.testing.assert_array_equal(a.boxes, b.boxes)
        np.testing.assert_array_equal(a.labels, b.labels)
        np.testing.assert_allclose(a.features, b.features, rtol=1e-3, atol=1e-3)  # stored as float16
        assert b.masks.shape[1:] == (96, 128)
    c = DetectionCache.open(dataset, "rand")
    assert len(c) == 5 and len(c[4]) == len(dets[4]) and len(c[-1]) == len(dets[4])
    boxes = list(c.iter_boxes())
    assert [b[0] for b in boxes] == list(range(5))
    # rerun: free
    assert run_detection(dataset, "rand", det).frames_run == 0
    # interrupted run: one chunk missing and meta not complete -> only that chunk is recomputed
    (root / "chunks" / "000002.npz").unlink()
    meta["complete"] = False
    (root / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match="incomplete"):
        DetectionCache.open(dataset, "rand")
    again = run_detection(dataset, "rand", det)
    assert again.frames_run == 2 and again.meta["complete"]
    np.testing.assert_array_equal(load_detections(dataset, "rand")[2].class_probs, dets[2].class_probs)


def test_other_settings_need_overwrite(dataset):
    run_detection(dataset, "k", _detector(0.05))
    with pytest.raises(OutputExistsError, match="`overwrite=True`"):
        run_detection(dataset, "k", _detector(0.3))
    c = run_detection(dataset, "k", _detector(0.3), overwrite=True)
    assert c.frames_run == 5 and c.meta["settings"]["score_thresh"] == 0.3
    with pytest.raises(InputError, match="no detections named"):
        DetectionCache.open(dataset, "nope")


def test_empty_frames(dataset):
    c = run_detection(dataset, "none", _detector(0.999), overwrite=True)
    dets = load_detections(dataset, "none")
    assert all(len(d) == 0 and d.masks.shape == (0, 96, 128) for d in dets) and c.meta["complete"]
