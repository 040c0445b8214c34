"""A class list other than the paper's six, end to end: dataset -> import -> label -> finetune -> eval."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from lookaround_cli.classes import parse_class_list, read_class_file
from lookaround_cli.cli.app import main
from lookaround_cli.detection.class_map import ClassMap
from lookaround_cli.errors import InputError
from lookaround_cli.io import coco as coco_io
from lookaround_cli.labeling.synthetic import write_box_dataset
from lookaround_cli.mapping.noise import BoxScene

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
CKPT = REPO / "data_samples" / "detector" / "compact_source.pt"
MINE = ("chair", "table", "lamp")


def test_class_lists_from_the_command_line_and_files(tmp_path: Path) -> None:
    assert parse_class_list("chair, table ,lamp") == MINE
    assert parse_class_list(None) is None and parse_class_list(" , ") is None
    txt = tmp_path / "classes.txt"
    txt.write_text("# my classes\nchair\n\n2 table\nlamp  # floor lamps too\n")
    yml = tmp_path / "data.yaml"
    yml.write_text("path: /x\nnames:\n  0: chair\n  1: table\n  2: lamp\n")
    coco = tmp_path / "cats.json"
    coco.write_text(json.dumps({"categories": [{"id": 5, "name": "lamp"}, {"id": 1, "name": "chair"}, {"id": 3, "name": "table"}]}))
    lst = tmp_path / "names.json"
    lst.write_text(json.dumps(list(MINE)))
    for f in (txt, yml, coco, lst):
        assert parse_class_list(str(f)) == MINE, f
    with pytest.raises(InputError, match="twice"):
        parse_class_list("chair,Chair")
    with pytest.raises(InputError, match="background"):
        parse_class_list("background,chair")
    empty = tmp_path / "empty.txt"
    empty.write_text("# nothing\n")
    with pytest.raises(InputError, match="no class names"):
        read_class_file(empty)


def test_synonyms_work_both_ways() -> None:
    cm = ClassMap.from_names(("couch", "potted plant", "dining table"), ("sofa", "table", "lamp"), require_match=False)
    assert cm.index.tolist() == [0, 1, -1, 2] and cm.missing_task_classes() == ["lamp"]
    with pytest.raises(InputError, match="none of the task classes"):
        ClassMap.from_names(("couch",), ("lamp",))


@pytest.fixture(scope="module")
def mine(tmp_path_factory) -> Path:
    """One synthetic room with two chairs, a table and a lamp (ground truth in these classes)."""
    root = tmp_path_factory.mktemp("custom") / "ds"
    scene = BoxScene(lo=[(-0.9, -0.3, 0.0), (0.6, 0.5, 0.0), (-0.4, -1.4, 0.0), (1.0, -1.2, 0.0)],
                     hi=[(-0.4, 0.2, 0.9), (1.1, 1.0, 0.9), (0.6, -0.8, 0.75), (1.3, -0.9, 1.6)],
                     classes=[1, 1, 2, 3])
    write_box_dataset(root, episodes=1, frames=12, width=160, height=120, seed=5, scenes=[scene], classes=MINE)
    return root


def _predictions(ds: Path) -> list[dict]:
    """A detector's COCO results in class names: the true masks, and in every third view the lamp called a chair."""
    gt = coco_io.load_coco(ds / "annotations" / "ground_truth.json")
    files = {im["id"]: im["file_name"] for im in gt["images"]}
    names = {c["id"]: c["name"] for c in gt["categories"]}
    out = []
    for k, a in enumerate(gt["annotations"]):
        name = names[a["category_id"]]
        wrong = name == "lamp" and a["image_id"] % 3 == 0
        out.append({"file_name": files[a["image_id"]], "category_name": "chair" if wrong else name,
                    "score": 0.6 if wrong else 0.9, "segmentation": a["segmentation"], "bbox": a["bbox"]})
    return out


def test_custom_classes_end_to_end(mine: Path, tmp_path: Path, capsys) -> None:
    ds = mine
    classes_file = tmp_path / "classes.txt"
    classes_file.write_text("\n".join(MINE) + "\n")
    pred = tmp_path / "pred.json"
    pred.write_text(json.dumps(_predictions(ds)))
    # import with the class list from a file
    assert main(["detect", str(ds), "--import", str(pred), "--detector", "mydet", "--classes", str(classes_file)]) == 0
    meta = json.loads((ds / "detections" / "mydet" / "meta.json").read_text())
    assert meta["class_names"] == list(MINE)
    # label: the voxel map and the labels are in the user's classes
    labels = ds / "labels" / "mine.json"
    assert main(["label", str(ds), "-d", "mydet", "--out", str(labels), "--classes", "chair,table,lamp"]) == 0
    doc = json.loads(labels.read_text())
    assert [c["name"] for c in doc["categories"]] == list(MINE)
    summary = doc["info"]["summary"]
    assert set(summary["instances_per_class"]) == set(MINE) and all(summary["instances_per_class"][c] >= 1 for c in MINE)
    assert all(len(a["class_probs"]) == 4 for a in doc["annotations"] if not a.get("iscrowd"))
    inst = json.loads((ds / "maps" / "mine" / "instances.json").read_text())
    assert {r["class"] if isinstance(r["class"], str) else MINE[r["class"] - 1] for r in inst["instances"]} <= set(MINE)
    q = summary["quality"]
    assert q["labels"]["overall"]["precision"] >= 0.9 and q["labels"]["overall"]["recall"] >= 0.5, q["labels"]["overall"]
    # the map outvotes the lamp's chair views: no chair label sits on the lamp
    gt = coco_io.load_coco(ds / "annotations" / "ground_truth.json")
    lamp_boxes = {a["image_id"]: a["bbox"] for a in gt["annotations"] if a["category_id"] == 3}
    for a in doc["annotations"]:
        if not a.get("iscrowd") and a["image_id"] in lamp_boxes and a["category_id"] == 1:
            assert _iou(a["bbox"], lamp_boxes[a["image_id"]]) < 0.5
    # a label --classes that differs from the detections' is refused
    assert main(["label", str(ds), "-d", "mydet", "--out", str(tmp_path / "x.json"), "--classes", "chair,lamp"]) == 2
    assert "classes" in capsys.readouterr().err
    # finetune the six-class sample detector: it learns the labels' classes; "table" starts from its dining-table head
    ft = tmp_path / "ft"
    assert main(["finetune", f"{ds}:{labels}", "--weights", str(CKPT), "--out", str(ft), "--epochs", "1", "--batch-size", "2",
                 "--micro-batch", "2", "--workers", "0", "--max-steps", "1", "--device", "cpu", "--lr", "1e-12", "--threads", "1"]) == 0
    assert "new to the starting detector" in capsys.readouterr().err
    ckpt = torch.load(ft / "model.pt", map_location="cpu", weights_only=False)
    cfg = json.loads((ft / "config.json").read_text())
    assert tuple(cfg["model_config"]["class_names"]) == MINE and cfg["train"]["init"]["new_classes"] == ["chair", "lamp"]
    src = torch.load(CKPT, map_location="cpu", weights_only=False)
    key = "roi_heads.box_predictor.cls_score.weight"
    w_src, w_ft = _state(src)[key], _state(ckpt)[key]
    assert w_ft.shape[0] == 4
    dining = 1 + list(src["model_config"]["class_names"]).index("dining table")
    np.testing.assert_allclose(w_ft[2].numpy(), w_src[dining].numpy(), atol=1e-6)  # table <- dining table
    np.testing.assert_allclose(w_ft[0].numpy(), w_src[0].numpy(), atol=1e-6)  # background kept
    # eval follows the class list: AP per user class against the ground truth
    assert main(["eval", "--weights", str(ft / "model.pt"), "--dataset", str(ds), "--precision", "fp32", "--device", "cpu"]) == 0
    metrics = json.loads((ds / "reports" / "eval-model" / "metrics.json").read_text())
    per = {c["name"]: c for c in metrics["boxes"]["per_class"]}
    assert set(per) == set(MINE) and all(per[c]["num_gt"] > 0 for c in MINE)


def _state(ckpt: dict) -> dict:
    return ckpt.get("model", ckpt.get("state_dict", ckpt))


def _iou(a: list[float], b: list[float]) -> float:
    ax1, ay1, bx1, by1 = a[0] + a[2], a[1] + a[3], b[0] + b[2], b[1] + b[3]
    iw, ih = max(0.0, min(ax1, bx1) - max(a[0], b[0])), max(0.0, min(ay1, by1) - max(a[1], b[1]))
    inter = iw * ih
    return inter / max(1e-9, a[2] * a[3] + b[2] * b[3] - inter)
