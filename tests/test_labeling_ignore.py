"""Ignore regions in the pseudo-labels: the detector's unsure, unlabelled detections as crowd boxes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.detection.sources import open_source
from lookaround_cli.evaluation.label_quality import label_quality
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.labeling import LabelConfig, run_label
from lookaround_cli.labeling.synthetic import write_box_dataset

NOART = LabelConfig(artefacts=False)
FRAME = 2


@pytest.fixture(scope="module")
def box_ds(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ignore") / "ds"
    write_box_dataset(root, episodes=1, frames=8, width=320, height=240, seed=0)
    return root


class WithUnsure:
    """Ground-truth detections (score 1) plus, in one frame, three unsure ones: a 'tv' at 0.3 in
    the top-left corner, a copy of the frame's first object at 0.3 and a box at 0.05."""

    def __init__(self, ds: Dataset) -> None:
        self.base = open_source(ds, "gt", None)
        self.name = "gt-unsure"
        self.class_names = self.base.class_names

    def get(self, i: int, depth=None) -> FrameDetections:
        d = self.base.get(i, depth)
        if i != FRAME:
            return d
        h, w = d.masks.shape[1:]
        corner = np.zeros((1, h, w), bool)
        corner[0, 0:30, 0:40] = True
        faint = np.zeros((1, h, w), bool)
        faint[0, 200:230, 280:310] = True
        k1 = d.class_probs.shape[1]
        tv = self.class_names.index("tv") + 1

        def probs(k: int, s: float) -> np.ndarray:
            p = np.zeros((1, k1), np.float32)
            p[0, k], p[0, 0] = s, 1 - s
            return p

        first = int(d.labels[0])
        return FrameDetections(np.concatenate([d.masks, corner, d.masks[:1], faint]),
                               np.concatenate([d.class_probs, probs(tv, 0.3), probs(first, 0.3), probs(tv, 0.05)]),
                               np.concatenate([d.scores, [0.3, 0.3, 0.05]]), np.concatenate([d.labels, [tv, first, tv]]))

    def describe(self) -> dict:
        return {"name": self.name}


@pytest.mark.parametrize("method", ["self-training", "reconciliation"])
def test_unsure_unlabelled_detections_become_crowd_boxes(box_ds: Path, tmp_path: Path, method: str) -> None:
    ds = Dataset(box_ds)
    cfg = dataclasses.replace(NOART, method=method)
    res = run_label(ds, WithUnsure(ds), tmp_path / "with.json", cfg)
    crowd = [a for a in res.coco["annotations"] if a["iscrowd"]]
    labels = [a for a in res.coco["annotations"] if not a["iscrowd"]]
    # only the corner box: the copy overlaps its object's label, the faint one is below 0.1
    assert len(crowd) == 1 and res.summary.ignore_regions == 1
    a = crowd[0]
    assert a["image_id"] == FRAME + 1 and a["ignore_region"] and a["score"] == pytest.approx(0.3)
    assert a["bbox"] == [0.0, 0.0, 40.0, 30.0] and a["segmentation"] == [[0.0, 0.0, 40.0, 0.0, 40.0, 30.0, 0.0, 30.0]]
    assert res.summary.labels == len(labels) > 0
    assert len({x["id"] for x in res.coco["annotations"]}) == len(res.coco["annotations"])
    assert any("ignore regions: 1" in n for n in res.summary.notes)
    # switched off: the same labels and no crowd; the quality numbers do not count crowd boxes
    off = run_label(ds, WithUnsure(ds), tmp_path / "off.json", dataclasses.replace(cfg, ignore_score_threshold=None))
    assert [x for x in off.coco["annotations"] if x["iscrowd"]] == [] and off.summary.ignore_regions == 0
    strip = lambda anns: [{k: v for k, v in x.items() if k != "id"} for x in anns]  # noqa: E731
    assert strip(labels) == strip(off.coco["annotations"])
    gt = ds.root / "annotations" / "ground_truth.json"
    assert label_quality(gt, res.coco).to_dict() == label_quality(gt, off.coco).to_dict()
    # a threshold above the corner box's score writes nothing
    hi = run_label(ds, WithUnsure(ds), tmp_path / "hi.json", dataclasses.replace(cfg, ignore_score_threshold=0.35))
    assert hi.summary.ignore_regions == 0
