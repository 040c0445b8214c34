"""The real-recording walkthrough of docs/your-detector.md (its commands, a shorter fine-tune): a real RGB-D
sequence (Open3D / ICL-NUIM living room) ingested, detections imported from the shipped file, labels,
a short fine-tune and the label-free consistency score before and after, on the same map instances."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.cli.app import main

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
PRED = REPO / "data_samples" / "detections" / "livingroom_compact_source.json"
CKPT = REPO / "data_samples" / "detector" / "compact_source.pt"
FRAMES = 31


def _box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of xywh boxes a (N, 4) against b (M, 4)."""
    ax1, ay1, bx1, by1 = a[:, 0] + a[:, 2], a[:, 1] + a[:, 3], b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]
    iw = np.clip(np.minimum(ax1[:, None], bx1[None]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(ay1[:, None], by1[None]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = iw * ih
    return inter / (a[:, 2:].prod(1)[:, None] + b[:, 2:].prod(1)[None] - inter)


def test_walkthrough_on_the_living_room(shared_data: Path, tmp_path: Path, capsys) -> None:
    src = shared_data / "open3d_livingroom"
    if not src.is_dir():
        pytest.skip(f"{src} not found")
    ds = tmp_path / "livingroom"
    # 1. ingest every 7th frame (the frames the shipped file was made on)
    assert main(["ingest", str(src), "--out", str(ds), "--stride", "7"]) == 0
    # 2. import the shipped detections
    assert main(["detect", str(ds), "--import", str(PRED), "--detector", "compact-source",
                 "--classes", ",".join(DEFAULT_TASK_CLASSES)]) == 0
    mine = json.loads(PRED.read_text())
    err = capsys.readouterr().err
    assert f"{FRAMES} frames, {len(mine)} of {len(mine)} detections imported" in err.replace("\n", " ")
    # 3. labels (and a YOLO-seg export of them)
    assert main(["label", str(ds), "-d", "compact-source", "--export", "yolo"]) == 0
    labels = ds / "labels" / "reconciliation.json"
    doc = json.loads(labels.read_text())
    objs = [a for a in doc["annotations"] if not a.get("iscrowd")]
    by_inst: dict[int, list[dict]] = {}
    for a in objs:
        by_inst.setdefault(a["instance_id"], []).append(a)
    # the room's low wooden cabinet, which this sim-trained detector calls a couch, is one 3D instance
    # that projects into nearly every frame, including those where the detector missed it
    couch = [v for v in by_inst.values() if v[0]["category_id"] == 1]
    assert couch and max(len(v) for v in couch) >= FRAMES - 2
    assert doc["info"]["summary"]["frames_gained"] >= 1
    assert (ds / "exports" / "reconciliation-yolo" / "data.yaml").is_file()
    # 4. consistency of the imported detections on the map's instances
    assert main(["eval", "--consistency", "--dataset", str(ds), "--detections", "compact-source", "--labels", str(labels)]) == 0
    before = json.loads((ds / "reports" / "consistency-compact-source" / "consistency.json").read_text())
    # independently: a view counts when a detection scoring >= 0.5 overlaps it with box IoU >= 0.3, the
    # best-overlapping one (any class) has the instance's class (one instance per frame: no contention)
    if all(len({a["instance_id"] for a in objs if a["image_id"] == i}) <= 1 for i in {a["image_id"] for a in objs}):
        files = {im["id"]: im["file_name"] for im in doc["images"]}
        shares = []
        for views in by_inst.values():
            good = 0
            for a in views:
                dets = [d for d in mine if d["file_name"] == files[a["image_id"]] and d["score"] >= 0.5]
                if not dets:
                    continue
                iou = _box_iou(np.array([a["bbox"]]), np.array([d["bbox"] for d in dets]))[0]
                if iou.max() >= 0.3 and dets[int(iou.argmax())]["category_id"] == a["category_id"]:
                    good += 1
            if len(views) >= 3:
                shares.append(good / len(views))
        assert before["summary"]["consistency"] == pytest.approx(float(np.mean(shares)), abs=1e-9)
    # 5. a short fine-tune of the same detector on the labels, its detections, the score again
    ft = tmp_path / "ft"
    assert main(["finetune", f"{ds}:{labels}", "--weights", str(CKPT), "--out", str(ft), "--max-steps", "2", "--batch-size", "2",
                 "--micro-batch", "2", "--workers", "0", "--device", "cpu", "--threads", "1", "--seed", "0"]) == 0
    assert main(["detect", str(ds), "--weights", str(ft / "model.pt"), "--detector", "finetuned", "--precision", "fp32",
                 "--device", "cpu", "--threads", "1"]) == 0
    assert main(["eval", "--consistency", "--dataset", str(ds), "--detections", "finetuned", "--labels", str(labels)]) == 0
    after = json.loads((ds / "reports" / "consistency-finetuned" / "consistency.json").read_text())
    # the same instances and views, scored for both detectors
    assert [(r["instance_id"], r["views"]) for r in after["instances"]] == [(r["instance_id"], r["views"]) for r in before["instances"]]
    for rep in (before, after):
        s = rep["summary"]
        assert 0 <= s["consistency"] <= s["detection_rate_mean"] <= 1
