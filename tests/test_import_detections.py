"""``detect --import``: another detector's COCO results into the detection cache, so that ``label`` works unchanged."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.cli.app import main
from lookaround_cli.detection.cache import DetectionCache
from lookaround_cli.detection.import_results import ImportConfig, import_predictions
from lookaround_cli.errors import InputError
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.dataset import Dataset

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
LOG = REPO / "data_samples" / "logs" / "source-seed1-frontier"
CKPT = REPO / "data_samples" / "detector" / "compact_source.pt"
SIX = ",".join(DEFAULT_TASK_CLASSES)


@pytest.fixture(scope="module")
def bundled(tmp_path_factory) -> tuple[Path, Path]:
    """8 frames of the bundled simulator log, the bundled detector's cache ``compact_source`` and its COCO results."""
    root = tmp_path_factory.mktemp("import")
    ds = root / "ds"
    assert main(["ingest", str(LOG), "--out", str(ds), "--stride", "15", "--max-frames", "8"]) == 0
    assert main(["detect", str(ds), "--weights", str(CKPT), "--precision", "fp32", "--device", "cpu", "--threads", "1"]) == 0
    pred = root / "pred.json"
    assert main(["detect", str(ds), "--export", str(pred), "--detector", "compact_source"]) == 0
    return ds, pred


def _without_run_details(doc: dict) -> bytes:
    """The label file's bytes minus what names the run rather than the labels: its date, the detection
    source (cache name, path, key) and the timing."""
    doc = json.loads(json.dumps(doc))
    info = doc["info"]
    for k in ("date_created", "detections"):
        info.pop(k)
    info["summary"].pop("timing")
    info["summary"].pop("detections", None)
    return json.dumps(doc, sort_keys=True).encode()


def test_round_trip_gives_identical_labels(bundled) -> None:
    ds, pred = bundled
    items = json.loads(pred.read_text())
    assert items and {"file_name", "segmentation", "class_probs", "score", "bbox", "category_name"} <= set(items[0])
    assert main(["detect", str(ds), "--import", str(pred), "--detector", "imported", "--classes", SIX]) == 0
    a, b = DetectionCache.open(ds, "compact_source"), DetectionCache.open(ds, "imported")
    assert b.meta["detector"]["source"] == "import" and b.meta["feature_dim"] == 0
    for fa, fb in zip(a, b):  # the cache's numbers come back exactly
        for key in ("masks", "class_probs", "scores", "labels", "boxes"):
            np.testing.assert_array_equal(getattr(fa, key), getattr(fb, key), err_msg=key)
        assert fb.features is None and (len(fa) == 0 or fa.features is not None)
    outs = {}
    for name in ("compact_source", "imported"):
        outs[name] = ds / "labels" / f"rt-{name}.json"
        assert main(["label", str(ds), "-d", name, "--out", str(outs[name]), "--no-artefacts"]) == 0
    da, db = (json.loads(p.read_text()) for p in outs.values())
    assert da["annotations"], "the round trip must compare real labels"
    # images, annotations and categories are byte for byte the same in the two files
    for key in ("images", "annotations", "categories"):
        assert json.dumps(da[key]).encode() == json.dumps(db[key]).encode(), key
    assert _without_run_details(da) == _without_run_details(db)
    # importing the same file again is free; another file under that name needs --overwrite
    assert main(["detect", str(ds), "--import", str(pred), "--detector", "imported", "--classes", SIX]) == 0
    other = pred.with_name("other.json")
    other.write_text(json.dumps(items[:3]))
    assert main(["detect", str(ds), "--import", str(other), "--detector", "imported", "--classes", SIX]) == 2


def _square_polygon(x0: float, y0: float, x1: float, y1: float) -> list[float]:
    return [x0, y0, x1, y0, x1, y1, x0, y1]


def test_polygons_scores_and_class_tables(bundled, tmp_path: Path) -> None:
    from pycocotools import mask as pc_mask

    ds_root, _ = bundled
    ds = Dataset(ds_root)
    h, w = ds.cameras[ds.records[0].camera].height, ds.cameras[ds.records[0].camera].width
    tri = [40.5, 30.2, 200.0, 60.0, 90.0, 180.7]
    items = [
        # polygon (two parts), a category name with a synonym, score only
        {"file_name": ds.records[0].rgb, "category_name": "sofa", "score": 0.8,
         "segmentation": [tri, _square_polygon(250, 150, 300, 200)]},
        # an absolute path, uncompressed RLE
        {"file_name": str(ds_root / ds.records[1].rgb), "category_name": "tv", "score": 0.6, "segmentation": None},
    ]
    m = np.zeros((h, w), bool)
    m[10:40, 10:60] = True
    items[1]["segmentation"] = {"size": [h, w], "counts": coco_io._counts_from_mask(m)}
    p = tmp_path / "poly.json"
    p.write_text(json.dumps(items))
    cache, rep = import_predictions(ds, p, "poly", ImportConfig(classes=DEFAULT_TASK_CLASSES))
    f0, f1 = cache[0], cache[1]
    want = pc_mask.decode(pc_mask.merge(pc_mask.frPyObjects([tri, _square_polygon(250, 150, 300, 200)], h, w))).astype(bool)
    np.testing.assert_array_equal(f0.masks[0], want)  # rasterised exactly as pycocotools does
    np.testing.assert_array_equal(f1.masks[0], m)
    assert f0.labels.tolist() == [1]  # sofa -> couch
    np.testing.assert_allclose(f0.class_probs[0], [0.2, 0.8, 0, 0, 0, 0, 0], atol=1e-7)  # score on the class, rest background
    x, y, bw, bh = coco_io.bbox_from_mask(want)
    np.testing.assert_array_equal(f0.boxes[0], [x, y, x + bw, y + bh])  # no bbox: the mask's tight box
    assert rep.frames_not_in_file == len(ds) - 2 and len(cache[2]) == 0
    uni, _ = import_predictions(ds, p, "uniform", ImportConfig(classes=DEFAULT_TASK_CLASSES, rest="uniform"))
    np.testing.assert_allclose(uni[0].class_probs[0], [0.2 / 6] + [0.8] + [0.2 / 6] * 5, atol=1e-7)

    # a detector with its own (COCO-like) label space: a dict with categories; ids mapped by name,
    # declared classes outside the task dropped and counted, class_probs summed onto the task classes
    rle = coco_io.mask_to_rle(m)
    doc = {"categories": [{"id": 3, "name": "person"}, {"id": 7, "name": "couch"}, {"id": 9, "name": "tv"}],
           "images": [{"id": 100 + r.index, "file_name": r.rgb} for r in ds.records],
           "annotations": [{"image_id": 101, "category_id": 7, "score": 0.7, "segmentation": rle,
                            "class_probs": [0.1, 0.2, 0.6, 0.1]},
                           {"image_id": 102, "category_id": 3, "score": 0.9, "segmentation": rle}]}
    p2 = tmp_path / "coco_like.json"
    p2.write_text(json.dumps(doc))
    c2, rep2 = import_predictions(ds, p2, "cocolike", ImportConfig(classes=("couch", "tv")))
    assert c2.class_names == ["couch", "tv"] and rep2.dropped_classes == {"person": 1} and rep2.imported == 1
    np.testing.assert_allclose(c2[1].class_probs[0], np.array([0.1, 0.6, 0.1]) / 0.8, rtol=1e-6)
    assert c2[1].scores[0] == pytest.approx(0.7) and len(c2[2]) == 0
    # Ultralytics numbers images by their file stem: rgb/000015.jpg is image_id 15
    stem = int(Path(ds.records[3].rgb).stem)
    p3 = tmp_path / "yolo_ids.json"
    p3.write_text(json.dumps([{"image_id": stem, "category_id": 2, "score": 0.5, "segmentation": rle}]))
    c3, rep3 = import_predictions(ds, p3, "yolo", ImportConfig(classes=DEFAULT_TASK_CLASSES))
    assert len(c3[3]) == 1 and c3[3].labels[0] == 2 and any("stem" in n for n in rep3.notes)


@pytest.mark.parametrize("case, needle", [
    ("unknown_image", "is not a frame of"),
    ("other_class", "is not a task class"),
    ("mask_size", "mask size"),
    ("category_id", "outside the task classes"),
    ("bad_probs", "sum to 1"),
])
def test_errors_name_the_file_and_the_detection(bundled, tmp_path: Path, capsys, case: str, needle: str) -> None:
    ds_root, pred = bundled
    items = json.loads(pred.read_text())[:4]
    bad = dict(items[2])
    if case == "unknown_image":
        bad["file_name"] = "rgb/999999.jpg"
    elif case == "other_class":
        bad.pop("category_id")
        bad["category_name"] = "giraffe"
        bad.pop("class_probs")
    elif case == "mask_size":
        bad["segmentation"] = coco_io.mask_to_rle(np.ones((10, 12), bool))
    elif case == "category_id":
        bad.pop("category_name")
        bad["category_id"] = 9
    else:
        bad["class_probs"] = [0.5] * len(bad["class_probs"])
    items[2] = bad
    p = tmp_path / f"{case}.json"
    p.write_text(json.dumps(items))
    assert main(["detect", str(ds_root), "--import", str(p), "--detector", case, "--classes", SIX]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and f"{p}: detection 2" in err and "Traceback" not in err and len(err.splitlines()) == 1, err
    assert not (ds_root / "detections" / case / "meta.json").exists()
    if case == "other_class":  # skipping such detections is a choice
        cache, rep = import_predictions(Dataset(ds_root), p, case, ImportConfig(classes=DEFAULT_TASK_CLASSES, drop_other_classes=True))
        assert rep.dropped_classes == {"giraffe": 1} and rep.imported == 3
    if case == "unknown_image":  # so is leaving out images that are no frame (a detector run on a longer recording)
        cache, rep = import_predictions(Dataset(ds_root), p, case, ImportConfig(classes=DEFAULT_TASK_CLASSES, skip_unknown_images=True))
        assert rep.unknown_images == 1 and rep.imported == 3 and sum(len(f) for f in cache) == 3


def test_cli_needs_a_name_and_no_weights(bundled, capsys) -> None:
    ds_root, pred = bundled
    assert main(["detect", str(ds_root), "--import", str(pred)]) == 2
    assert "--detector NAME" in capsys.readouterr().err
    assert main(["detect", str(ds_root), "--import", str(pred), "--detector", "x", "--weights", str(CKPT)]) == 2
    assert main(["detect", str(ds_root)]) == 2
    with pytest.raises(InputError, match="rest"):
        ImportConfig(rest="spread").validate()


def test_category_and_image_tables_of_a_coco_file() -> None:
    from lookaround_cli.detection.import_results import _categories, _images

    doc = {"categories": [{"id": "2", "name": "tv"}], "images": [{"id": 7, "file_name": "a/b.jpg"}]}
    assert _categories(doc, "f.json") == {2: "tv"} and _images(doc, "f.json") == {7: "a/b.jpg"}
    assert _categories([], "f.json") is None and _images({"categories": []}, "f.json") is None
    with pytest.raises(InputError, match=r"^f.json: categories need 'id' and 'name'$"):
        _categories({"categories": [{"id": 1}]}, "f.json")
    with pytest.raises(InputError, match=r"^f.json: images need 'id' and 'file_name'$"):
        _images({"images": [{"file_name": "x.jpg"}]}, "f.json")
