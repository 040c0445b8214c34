"""``label --export yolo|coco``: pseudo-labels in the layouts trainers read, read back by independent readers."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import yaml

from lookaround_cli.cli.app import main
from lookaround_cli.io import coco as coco_io
from lookaround_cli.labeling.export_yolo import mask_polygon
from lookaround_cli.labeling.synthetic import write_box_dataset

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def labelled(tmp_path_factory) -> tuple[Path, Path]:
    """A 2-episode synthetic dataset and its reconciliation labels (from ground-truth detections)."""
    root = tmp_path_factory.mktemp("export") / "ds"
    write_box_dataset(root, episodes=2, frames=10, width=160, height=120, seed=2)
    labels = root / "labels" / "reconciliation.json"
    assert main(["label", str(root), "-d", "gt", "--no-artefacts", "--export", "yolo"]) == 0
    return root, labels


# ---------------------------------------------------------------- a YOLO-seg reader from the documented text format
def read_yolo(folder: Path, split: str) -> tuple[list[str], list[tuple[Path, list[tuple[int, np.ndarray]]]]]:
    """``names`` and, per image of ``split``, its objects as (class index, (P, 2) normalised polygon)."""
    cfg = yaml.safe_load((folder / "data.yaml").read_text())
    base = Path(cfg["path"])
    names = [cfg["names"][k] for k in sorted(cfg["names"])]
    assert cfg["nc"] == len(names)
    out = []
    for img in sorted((base / cfg[split]).iterdir()):
        txt = Path(str(img).replace("/images/", "/labels/")).with_suffix(".txt")  # Ultralytics' rule
        objs = []
        for line in txt.read_text().splitlines():
            v = line.split()
            objs.append((int(v[0]), np.array(v[1:], np.float64).reshape(-1, 2)))
        out.append((img, objs))
    return names, out


def polygon_mask(poly: np.ndarray, h: int, w: int) -> np.ndarray:
    """Rasterise a normalised polygon as Ultralytics does (``cv2.fillPoly`` in pixels)."""
    m = np.zeros((h, w), np.uint8)
    cv2.fillPoly(m, [np.round(poly * [w, h]).astype(np.int32)], 1)
    return m.astype(bool)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max(1, (a | b).sum()))


def test_yolo_export_reads_back_as_the_label_masks(labelled) -> None:
    root, labels = labelled
    coco = json.loads(labels.read_text())
    folder = root / "exports" / "reconciliation-yolo"
    names, train = read_yolo(folder, "train")
    _, val = read_yolo(folder, "val")
    assert names == [c["name"] for c in coco["categories"]]
    assert len(train) + len(val) == len(coco["images"]) and len(val) == 2  # the last 10 % of each episode
    by_file = {Path(im["file_name"]).name: im for im in coco["images"]}
    anns = coco_io.index_by_image(coco)
    ious = []
    for img, objs in train + val:
        im = by_file[img.name]
        assert img.read_bytes() == (root / im["file_name"]).read_bytes()
        mine = [a for a in anns[im["id"]] if not a.get("iscrowd")]
        assert [c for c, _ in objs] == [a["category_id"] - 1 for a in mine]
        for (_, poly), a in zip(objs, mine):
            assert poly.min() >= 0 and poly.max() <= 1
            ious.append(iou(polygon_mask(poly, im["height"], im["width"]), coco_io.segmentation_to_mask(a["segmentation"], im["height"], im["width"])))
    assert len(ious) > 20 and min(ious) > 0.9 and float(np.mean(ious)) > 0.98, (min(ious), np.mean(ious))
    val_frames = {by_file[img.name]["frame_index"] for img, _ in val}
    assert val_frames == {9, 19}


def test_mask_in_pieces_is_one_polygon() -> None:
    m = np.zeros((60, 80), bool)
    m[5:25, 5:30] = True
    m[30:55, 50:75] = True
    m[40:45, 10:14] = True
    poly = mask_polygon(m)
    assert poly is not None
    back = polygon_mask(poly / [80, 60], 60, 80)
    assert iou(back, m) > 0.95  # the zero-width bridges add only their one-pixel lines
    assert mask_polygon(np.zeros((10, 10), bool)) is None


def test_yolo_files_alone_train_one_step(labelled) -> None:
    """Targets built from nothing but the export folder train a torchvision Mask R-CNN for one step."""
    from lookaround_cli.detection.config import compact_config
    from lookaround_cli.detection.models import build_detector

    root, _ = labelled
    folder = root / "exports" / "reconciliation-yolo"
    names, train = read_yolo(folder, "train")
    images, targets = [], []
    for img, objs in train:
        if not objs:
            continue
        rgb = cv2.cvtColor(cv2.imread(str(img)), cv2.COLOR_BGR2RGB)
        h, w = rgb.shape[:2]
        masks = np.stack([polygon_mask(p, h, w) for _, p in objs])
        boxes = []
        for m in masks:
            ys, xs = np.nonzero(m)
            boxes.append([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
        boxes = np.array(boxes, np.float32)
        images.append(torch.from_numpy(rgb).permute(2, 0, 1).float() / 255)
        targets.append({"boxes": torch.from_numpy(boxes), "labels": torch.tensor([c + 1 for c, _ in objs]),
                        "masks": torch.from_numpy(masks.astype(np.uint8))})
        if len(images) == 2:
            break
    assert len(images) == 2
    torch.manual_seed(0)
    model = build_detector(compact_config(class_names=tuple(names), min_size=96, max_size=128, frozen_bn=False)).train()
    opt = torch.optim.SGD([p for p in model.parameters() if p.requires_grad], lr=1e-3, momentum=0.9)
    before = model.roi_heads.box_predictor.cls_score.weight.detach().clone()
    losses = model(images, targets)
    assert {"loss_classifier", "loss_box_reg", "loss_mask"} <= set(losses)
    total = sum(losses.values())
    assert torch.isfinite(total) and total.item() > 0
    opt.zero_grad()
    total.backward()
    opt.step()
    assert not torch.equal(before, model.roi_heads.box_predictor.cls_score.weight)


def test_coco_export_reads_back_through_pycocotools(labelled, tmp_path: Path, capsys) -> None:
    from pycocotools.coco import COCO

    root, labels = labelled
    out = tmp_path / "coco"
    assert main(["label", str(root), "--export-only", "--export", "coco", "--export-dir", str(out), "--val-fraction", "0.2"]) == 0
    orig = json.loads(labels.read_text())
    masks = {a["id"]: coco_io.segmentation_to_mask(a["segmentation"], 120, 160) for a in orig["annotations"] if not a.get("iscrowd")}
    seen = 0
    n_images = 0
    for part in ("train", "val"):
        api = COCO(str(out / "annotations" / f"instances_{part}.json"))
        n_images += len(api.getImgIds())
        for img_id in api.getImgIds():
            info = api.loadImgs(img_id)[0]
            assert (out / "images" / part / info["file_name"]).is_file()
            for a in api.loadAnns(api.getAnnIds(imgIds=img_id, iscrowd=False)):
                np.testing.assert_array_equal(api.annToMask(a).astype(bool), masks[a["id"]])
                seen += 1
    assert n_images == len(orig["images"]) and seen == len(masks) > 0
    assert len(COCO(str(out / "annotations" / "instances_val.json")).getImgIds()) == 4  # 20 % of each 10-frame episode
    # an existing export is kept unless --overwrite
    assert main(["label", str(root), "--export-only", "--export", "coco", "--export-dir", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["label", str(root), "--export-only", "--export", "coco", "--export-dir", str(out), "--overwrite"]) == 0
    assert main(["label", str(root), "--export-only", "--export", "voc", "--export-dir", str(tmp_path / "x")]) == 2


def test_export_overwrite_replaces_only_an_earlier_export(labelled, tmp_path: Path, capsys) -> None:
    """``--overwrite`` on ``--export-dir`` follows every command's output-folder rule (issue 25)."""
    root, _ = labelled
    mine = tmp_path / "my_training_set"
    mine.mkdir()
    (mine / "notes.txt").write_text("not lookaround's")
    args = ["label", str(root), "--export-only", "--export", "yolo", "--export-dir"]
    assert main([*args, str(mine), "--overwrite"]) == 2
    assert "refusing to replace" in capsys.readouterr().err
    assert (mine / "notes.txt").read_text() == "not lookaround's"  # kept
    # the dataset's own files are never an export folder
    assert main([*args, str(root / "rgb"), "--overwrite"]) == 2
    assert (root / "rgb").is_dir() and any((root / "rgb").iterdir())
    # an earlier export is replaced, and marks itself as one
    out = tmp_path / "yolo"
    assert main([*args, str(out)]) == 0
    marker = json.loads((out / "lookaround_export.json").read_text())
    assert marker["format"] == "lookaround-export" and marker["kind"] == "yolo"
    assert main([*args, str(out), "--overwrite"]) == 0 and (out / "data.yaml").is_file()
