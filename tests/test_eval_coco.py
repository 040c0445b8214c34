"""Box mAP (faster-coco-eval) against pycocotools, per-class numbers by hand, edge cases, label P/R."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from lookaround_cli.classes import coco_categories
from lookaround_cli.evaluation.coco_eval import evaluate_boxes
from lookaround_cli.evaluation.label_quality import greedy_match, label_quality
from lookaround_cli.evaluation.report import write_report

CLASSES = ("couch", "potted plant", "bed", "toilet", "tv", "dining table")


def _gt(images: list[dict], anns: list[dict]) -> dict:
    out = []
    for i, a in enumerate(anns):
        a = dict(a)
        a.setdefault("id", i + 1)
        a.setdefault("iscrowd", 0)
        a.setdefault("area", a["bbox"][2] * a["bbox"][3])
        out.append(a)
    return {"images": images, "annotations": out, "categories": coco_categories(CLASSES)}


def _random_case(seed: int) -> tuple[dict, list[dict]]:
    rng = np.random.default_rng(seed)
    images = [{"id": i + 1, "width": 320, "height": 240, "file_name": f"rgb/{i:06d}.png"} for i in range(12)]
    anns, preds = [], []
    for im in images:
        for _ in range(rng.integers(0, 5)):
            x, y = rng.uniform(0, 250), rng.uniform(0, 180)
            w, h = rng.uniform(8, 70), rng.uniform(8, 60)
            c = int(rng.integers(1, 7))
            anns.append({"image_id": im["id"], "category_id": c, "bbox": [x, y, w, h]})
            if rng.random() < 0.8:  # a jittered detection, sometimes of the wrong class
                j = rng.normal(0, 4, 4)
                preds.append({"image_id": im["id"], "category_id": c if rng.random() < 0.8 else int(rng.integers(1, 7)),
                              "bbox": [x + j[0], y + j[1], max(1.0, w + j[2]), max(1.0, h + j[3])], "score": float(rng.random())})
        for _ in range(rng.integers(0, 3)):  # false positives
            preds.append({"image_id": im["id"], "category_id": int(rng.integers(1, 7)),
                          "bbox": [float(rng.uniform(0, 250)), float(rng.uniform(0, 180)), 30.0, 30.0], "score": float(rng.random())})
    return _gt(images, anns), preds


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_agrees_with_pycocotools(seed):
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    gt, preds = _random_case(seed)
    ours = evaluate_boxes(gt, preds)
    cg = COCO()
    cg.dataset = copy.deepcopy(gt)
    cg.createIndex()
    cd = cg.loadRes(copy.deepcopy(preds))
    ev = COCOeval(cg, cd, "bbox")
    ev.evaluate()
    ev.accumulate()
    ev.summarize()
    np.testing.assert_allclose(ours.stats, ev.stats[:12], atol=1e-6, rtol=0)
    prec = ev.eval["precision"]
    for k, c in enumerate(ours.per_class):
        p50 = prec[0, :, k, 0, -1]
        if c.ap50 is None:
            assert np.all(p50 == -1)
        else:
            assert abs(c.ap50 - p50.mean()) < 1e-6


def _two_image_case() -> tuple[dict, list[dict]]:
    images = [{"id": 1, "width": 100, "height": 100, "file_name": "a.png"},
              {"id": 2, "width": 100, "height": 100, "file_name": "b.png"}]
    gt = _gt(images, [
        {"image_id": 1, "category_id": 1, "bbox": [10, 10, 20, 20]},  # couch A
        {"image_id": 1, "category_id": 5, "bbox": [50, 50, 20, 20]},  # tv B
        {"image_id": 2, "category_id": 1, "bbox": [0, 0, 30, 30]},  # couch C
    ])
    preds = [
        {"image_id": 1, "category_id": 1, "bbox": [10, 10, 20, 20], "score": 0.9},  # TP
        {"image_id": 1, "category_id": 1, "bbox": [60, 60, 10, 10], "score": 0.8},  # FP (IoU 0.25 with B, other class)
        {"image_id": 2, "category_id": 1, "bbox": [0, 0, 30, 30], "score": 0.7},  # TP
        {"image_id": 1, "category_id": 5, "bbox": [50, 50, 20, 20], "score": 0.6},  # TP
        {"image_id": 2, "category_id": 5, "bbox": [0, 0, 10, 10], "score": 0.95},  # FP
    ]
    return gt, preds


def test_per_class_by_hand():
    gt, preds = _two_image_case()
    r = evaluate_boxes(gt, preds)
    by = {c.name: c for c in r.per_class}
    # couch: TP 0.9, FP 0.8, TP 0.7 over 2 GT -> interpolated precision 1 up to recall 0.5 (51 of the
    # 101 recall points), 2/3 beyond (50 points)
    couch = (51 * 1.0 + 50 * 2 / 3) / 101
    # tv: FP 0.95 then TP 0.6 over 1 GT -> precision 0.5 at every recall point
    assert abs(by["couch"].ap50 - couch) < 1e-9
    assert abs(by["tv"].ap50 - 0.5) < 1e-9
    assert by["bed"].ap50 is None and by["bed"].num_gt == 0
    assert abs(r.map50 - (couch + 0.5) / 2) < 1e-6
    assert by["couch"].num_gt == 2 and by["couch"].num_pred == 3 and by["tv"].num_pred == 2
    q = label_quality(gt, preds)
    assert (q.per_class["couch"].tp, q.per_class["couch"].labels, q.per_class["couch"].gt) == (2, 3, 2)
    assert (q.per_class["tv"].tp, q.per_class["tv"].labels, q.per_class["tv"].gt) == (1, 2, 1)
    assert q.overall.precision == 3 / 5 and q.overall.recall == 1.0
    assert q.class_agnostic.tp == 3


def test_edge_cases_are_reported(tmp_path):
    gt, preds = _two_image_case()
    gt["images"].append({"id": 3, "width": 100, "height": 100, "file_name": "c.png"})  # no ground truth
    empty = evaluate_boxes(gt, [])
    assert empty.map50 == 0.0 and any("no predictions" in n for n in empty.notes)
    p2 = preds + [{"image_id": 3, "category_id": 1, "bbox": [0, 0, 5, 5], "score": 0.5},
                  {"image_id": 99, "category_id": 1, "bbox": [0, 0, 5, 5], "score": 0.5}]
    r = evaluate_boxes(gt, p2)
    assert r.images_without_gt == 1 and r.preds_on_images_without_gt == 1
    assert any("not in the ground truth" in n for n in r.notes)
    assert any("have no ground truth" in n for n in r.notes)
    # a label file (COCO dict) with its own ids and an extra class: matched by file name and class name
    labels = {"images": [{"id": 10, "file_name": "a.png", "width": 100, "height": 100},
                         {"id": 11, "file_name": "b.png", "width": 100, "height": 100}],
              "categories": [{"id": 1, "name": "tv"}, {"id": 2, "name": "couch"}, {"id": 3, "name": "lamp"}],
              "annotations": [{"id": 1, "image_id": 10, "category_id": 2, "bbox": [10, 10, 20, 20], "score": 0.9},
                              {"id": 2, "image_id": 10, "category_id": 1, "bbox": [50, 50, 20, 20], "score": 0.6},
                              {"id": 3, "image_id": 11, "category_id": 2, "bbox": [0, 0, 30, 30]},
                              {"id": 4, "image_id": 11, "category_id": 3, "bbox": [0, 0, 30, 30]}]}
    r2 = evaluate_boxes(gt, labels)
    by = {c.name: c for c in r2.per_class}
    assert by["couch"].ap50 == pytest.approx(1.0) and by["tv"].ap50 == pytest.approx(1.0)
    assert any("'lamp'" in n for n in r2.notes)
    q = label_quality(gt, labels)
    assert q.overall.tp == 3 and q.overall.labels == 3 and q.overall.recall == 1.0
    paths = write_report(tmp_path / "rep", r2, q, inputs={"gt": "x"})
    md = paths["markdown"].read_text()
    assert "mAP@50: 100.00" in md and "lamp" in md and "| couch |" in md
    assert json.loads(paths["json"].read_text())["boxes"]["map50"] == pytest.approx(1.0)
    for k in ("ap_png", "pr_png"):
        assert paths[k].read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(Exception, match="not in the ground truth"):
        evaluate_boxes(gt, preds, classes=["lamp"])


def test_greedy_match_gives_each_truth_to_the_best_scoring_label_once():
    gt = np.array([[0, 0, 10, 10], [20, 0, 10, 10]], float)
    labels = np.array([[1, 0, 10, 10],     # IoU 0.82 with gt 0
                       [0, 0, 10, 10],     # IoU 1.0 with gt 0, but scored lower: gt 0 is taken, nothing else fits
                       [21, 1, 10, 10],    # IoU 0.68 with gt 1
                       [40, 0, 10, 10]], float)  # on nothing
    pairs = greedy_match(labels, np.array([0.9, 0.5, 0.7, 0.99]), gt, 0.5)
    assert sorted(pairs) == [(0, 0), (2, 1)]
    assert greedy_match(labels, np.array([0.5, 0.9, 0.7, 0.99]), gt, 0.5) == [(1, 0), (2, 1)]
    assert greedy_match(labels, np.ones(4), gt, 0.9) == [(1, 0)]
    assert greedy_match(labels[:0], np.ones(0), gt, 0.5) == []
