"""COCO helpers: RLE codec (against pycocotools), boxes, annotations from instance maps, loading."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lookaround_cli.errors import InputError
from lookaround_cli.io import coco


def _random_masks(n: int = 20, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = [np.zeros((7, 5), bool), np.ones((6, 9), bool)]
    for _ in range(n):
        h, w = rng.integers(1, 40, 2)
        m = rng.random((h, w)) < rng.uniform(0.05, 0.95)
        out.append(m)
    blob = np.zeros((240, 320), bool)
    blob[50:120, 30:200] = True
    blob[60:70, 40:50] = False
    out.append(blob)
    return out


def test_rle_matches_pycocotools_and_round_trips():
    mask_utils = pytest.importorskip("pycocotools.mask")
    for m in _random_masks():
        ref = mask_utils.encode(np.asfortranarray(m.astype(np.uint8)))
        ours = coco.mask_to_rle(m)
        assert isinstance(ours["counts"], str)
        assert ours["counts"] == ref["counts"].decode("ascii")
        assert ours["size"] == [int(v) for v in ref["size"]]
        # Our own codec (the fallback without faster_coco_eval) gives the same string.
        assert coco._encode_counts(coco._counts_from_mask(m)) == ours["counts"]
        np.testing.assert_array_equal(coco.rle_to_mask(ours), m)
        assert coco.rle_area(ours) == int(m.sum()) == int(mask_utils.area(ref))
        if m.any():
            np.testing.assert_allclose(coco.rle_to_bbox(ours), mask_utils.toBbox(ref))


def test_uncompressed_counts_and_bad_rle():
    m = np.zeros((3, 4), bool)
    m[1, 2] = True
    runs = coco._counts_from_mask(m)
    np.testing.assert_array_equal(coco.rle_to_mask({"size": [3, 4], "counts": runs}), m)
    with pytest.raises(InputError):
        coco.rle_to_mask({"size": [3, 4], "counts": [1, 2]})
    with pytest.raises(InputError):
        coco.rle_to_mask({"counts": "abc"})


def test_bbox_from_mask_convention():
    m = np.zeros((10, 10), bool)
    assert coco.bbox_from_mask(m) == [0.0, 0.0, 0.0, 0.0]
    m[3, 4] = True
    assert coco.bbox_from_mask(m) == [4.0, 3.0, 1.0, 1.0]
    m[5:8, 2:6] = True
    assert coco.bbox_from_mask(m) == [2.0, 3.0, 4.0, 5.0]


def test_annotations_from_instances_and_document(tmp_path):
    inst = np.zeros((20, 30), np.int32)
    inst[2:6, 3:9] = 4  # class 1
    inst[10:12, 10:11] = 7  # class 3, 2 px
    inst[15:18, 20:25] = 9  # background class
    lut = np.zeros(10, np.int64)
    lut[4], lut[7], lut[9] = 1, 3, 0
    anns = coco.annotations_from_instances(inst, lut, image_id=5, first_ann_id=11, min_area_px=1)
    assert [a["instance_id"] for a in anns] == [4, 7]
    assert [a["id"] for a in anns] == [11, 12]
    a = anns[0]
    assert a["category_id"] == 1 and a["iscrowd"] == 0 and a["image_id"] == 5
    assert a["bbox"] == [3.0, 2.0, 6.0, 4.0] and a["area"] == 24.0
    np.testing.assert_array_equal(coco.rle_to_mask(a["segmentation"]), inst == 4)
    assert len(coco.annotations_from_instances(inst, {4: 1, 7: 3}, 5, min_area_px=3)) == 1
    doc = coco.make_coco([coco.make_image(5, 30, 20, "rgb/000005.png", stamp_ns=123)], anns)
    assert [c["id"] for c in doc["categories"]] == [1, 2, 3, 4, 5, 6]
    path = tmp_path / "gt.json"
    coco.save_coco(path, doc)
    back = coco.load_coco(path)
    assert back["images"][0]["stamp_ns"] == 123
    assert coco.index_by_image(back)[5][1]["instance_id"] == 7


def test_load_coco_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        coco.load_coco(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(InputError, match="invalid JSON"):
        coco.load_coco(bad)
    bad.write_text(json.dumps({"images": [], "annotations": []}))
    with pytest.raises(InputError, match="categories"):
        coco.load_coco(bad)
    bad.write_text(json.dumps({"images": [{"id": 1}], "annotations": [{"id": 1, "image_id": 2, "category_id": 1}],
                               "categories": [{"id": 1}]}))
    with pytest.raises(InputError, match="unknown image"):
        coco.load_coco(bad)


def test_decode_joined_counts_matches_pycocotools():
    """The vectorised decoder of many masks (detection cache, rles_to_masks) against pycocotools,
    on random masks of one size (empty, full, foreground first, long runs with large deltas), and
    its errors on damaged text."""
    mask_utils = pytest.importorskip("pycocotools.mask")
    rng = np.random.default_rng(3)
    h, w = 37, 53
    masks = [np.zeros((h, w), bool), np.ones((h, w), bool)]
    for k in range(30):
        m = rng.random((h, w)) < rng.uniform(0.01, 0.99)
        if k % 3 == 0:  # big blobs: long runs, deltas over several 5-bit groups, both signs
            m = np.zeros((h, w), bool)
            y, x = rng.integers(0, h - 5), rng.integers(0, w - 5)
            m[y:y + rng.integers(2, h - y), x:x + rng.integers(2, w - x)] = True
        masks.append(m)
    masks.append(np.eye(h, w, dtype=bool))
    masks[-1][0, 0] = True  # starts with foreground: counts begin with 0
    strings = [mask_utils.encode(np.asfortranarray(m.astype(np.uint8)))["counts"] for m in masks]
    joined = np.frombuffer(b"\n".join(strings), np.uint8)
    out = coco.decode_joined_counts(joined, len(masks), h, w)
    assert out.dtype == bool and out.shape == (len(masks), h, w) and out.flags["C_CONTIGUOUS"]
    ref = np.stack([mask_utils.decode({"size": [h, w], "counts": s}).astype(bool) for s in strings])
    np.testing.assert_array_equal(out, ref)
    np.testing.assert_array_equal(out, np.stack(masks))
    rles = [{"size": [h, w], "counts": s.decode("ascii")} for s in strings]
    np.testing.assert_array_equal(coco.rles_to_masks(rles, h, w), ref)
    # damaged: wrong count of strings, a bad character, a count cut off, runs not adding up
    with pytest.raises(InputError, match="counts strings"):
        coco.decode_joined_counts(joined, len(masks) + 1, h, w)
    bad = bytearray(b"\n".join(strings))
    bad[2] = ord(" ")
    with pytest.raises(InputError):
        coco.decode_joined_counts(np.frombuffer(bytes(bad), np.uint8), len(masks), h, w)
    with pytest.raises(InputError, match="cut off"):
        coco.decode_joined_counts(np.frombuffer(strings[5] + b"o", np.uint8), 1, h, w)
    with pytest.raises(InputError, match="sum to"):
        coco.decode_joined_counts(np.frombuffer(strings[5], np.uint8), 1, h, w + 1)


def test_read_json_names_the_file_and_what_it_is(tmp_path):
    """One reader for every JSON input (COCO files, predictions, eval inputs), one line per failure."""
    from lookaround_cli.io.coco import read_json

    (tmp_path / "ok.json").write_text('{"a": 1}')
    assert read_json(tmp_path / "ok.json", "predictions file") == {"a": 1}
    with pytest.raises(InputError, match=r"missing.json: predictions file not found"):
        read_json(tmp_path / "missing.json", "predictions file")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(InputError, match=r"bad.json: predictions file is invalid JSON"):
        read_json(tmp_path / "bad.json", "predictions file")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(InputError, match=r"bin.json: predictions file is not a JSON text file"):
        read_json(tmp_path / "bin.json", "predictions file")
