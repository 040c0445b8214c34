"""``label`` on a known scene: instances, projected masks, noise, episodes, methods, COCO output."""

from __future__ import annotations

import dataclasses

import json
from pathlib import Path

import numpy as np
import pytest

from lookaround_cli.config_override import override
from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.detection.sources import GroundTruth, open_source, parse_source_name
from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.labeling import LabelConfig, load_label_config, run_label
from lookaround_cli.labeling.synthetic import DEFAULT_BOXES, write_box_dataset

FRAMES = 16
NOART = LabelConfig(artefacts=False)


@pytest.fixture(scope="module")
def scene_ds(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("label") / "ds"
    write_box_dataset(root, episodes=2, frames=FRAMES, width=320, height=240, seed=0)
    return root


def _gt_masks(ds: Dataset, gt: GroundTruth, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    g = gt.frames[i]
    intr = ds.intrinsics(i)
    return g.masks(intr.height, intr.width), g.labels, g.instance_ids


def _label_masks(coco: dict, image_id: int, h: int, w: int) -> list[tuple[np.ndarray, dict]]:
    return [(coco_io.rle_to_mask(a["segmentation"]), a) for a in coco["annotations"] if a["image_id"] == image_id]


def _agreement(ds: Dataset, gt: GroundTruth, frames_masks) -> tuple[float, float]:
    """(fraction of ground-truth object pixels covered by a label of the right class,
    fraction covered by a label of a wrong class)."""
    ok = wrong = total = 0
    for i, items in frames_masks:
        gm, gl, _ = _gt_masks(ds, gt, i)
        cls = np.zeros(gm.shape[1:], np.int64)
        for m, c in zip(gm, gl):
            cls[m] = c
        right = np.zeros(cls.shape, bool)
        bad = np.zeros(cls.shape, bool)
        for m, c in items:
            right |= m & (cls == c)
            bad |= m & (cls > 0) & (cls != c)
        total += int((cls > 0).sum())
        ok += int(right.sum())
        wrong += int((bad & ~right).sum())
    return ok / total, wrong / total


def test_gt_detections_give_one_instance_per_object_and_matching_masks(scene_ds: Path, tmp_path: Path) -> None:
    res = run_label(scene_ds, "gt", tmp_path / "rec.json", NOART)
    s = res.summary
    n_obj = len(DEFAULT_BOXES)
    assert s.instances == 2 * n_obj
    assert s.instances_per_class == {c: 2 for c in ("couch", "potted plant", "bed", "toilet", "tv", "dining table")}
    for g in res.groups:
        assert sorted(g.instances.classes.tolist()) == sorted(b[2] for b in DEFAULT_BOXES)
        assert np.allclose(g.disagreement, 0.0)
    ds = Dataset(scene_ds)
    gt = GroundTruth.load(ds, res.coco["info"]["config"]["classes"])
    ious = []
    for i in range(len(ds)):
        gm, gl, _ = _gt_masks(ds, gt, i)
        for m, a in _label_masks(res.coco, i + 1, 240, 320):
            inter = (gm & m[None]).reshape(len(gm), -1).sum(1)
            k = int(np.argmax(inter))
            ious.append(inter[k] / (gm[k] | m).sum())
            assert gl[k] == a["category_id"]
    assert np.mean(ious) > 0.9 and np.percentile(ious, 10) > 0.75, (np.mean(ious), np.min(ious))
    q = s.quality["labels"]["overall"]
    assert q["precision"] > 0.95 and q["recall"] > 0.95


def test_frames_without_detections_still_get_labels(scene_ds: Path, tmp_path: Path) -> None:
    ds = Dataset(scene_ds)
    base = open_source(ds, "gt", None)
    dropped = set(range(0, len(ds), 4))

    class Dropping:
        name = "gt-dropped"
        class_names = base.class_names

        def get(self, i: int, depth=None) -> FrameDetections:
            d = base.get(i, depth)
            return d.select(np.zeros(len(d), bool)) if i in dropped else d

        def describe(self) -> dict:
            return {"name": self.name}

    res = run_label(ds, Dropping(), tmp_path / "rec.json", NOART)
    assert res.summary.frames_gained == len(dropped)
    gt = GroundTruth.load(ds, base.class_names)
    ious = []
    for i in sorted(dropped):
        gm, gl, _ = _gt_masks(ds, gt, i)
        labs = _label_masks(res.coco, i + 1, 240, 320)
        assert len(labs) >= len(gm) - 1  # every visible object (an edge sliver may be under min_area)
        for m, a in labs:
            inter = (gm & m[None]).reshape(len(gm), -1).sum(1)
            k = int(np.argmax(inter))
            assert gl[k] == a["category_id"]
            ious.append(inter[k] / (gm[k] | m).sum())
    assert np.mean(ious) > 0.9


@pytest.mark.parametrize("merge", [False, True], ids=["paper-rule", "codetection-merge"])
def test_view_dependent_noise_is_reconciled(scene_ds: Path, tmp_path: Path, merge: bool) -> None:
    ds = Dataset(scene_ds)
    # the paper-rule case is the paper's map alone: no view-support filter, no floor clearance
    paper = {} if merge else {"min_view_support": None, "floor_clearance": None}
    res = run_label(ds, "gt-noisy:1", tmp_path / "rec.json", dataclasses.replace(NOART, merge_codetected=merge, **paper))
    gt = GroundTruth.load(ds, res.coco["info"]["config"]["classes"])
    src = open_source(ds, "gt-noisy:1", None, gt=gt)
    raw = [(i, list(zip(d.masks, d.labels))) for i in range(len(ds)) for d in [src.get(i)]]
    labs = [(i, [(m, a["category_id"]) for m, a in _label_masks(res.coco, i + 1, 240, 320)]) for i in range(len(ds))]
    raw_ok, raw_bad = _agreement(ds, gt, raw)
    lab_ok, lab_bad = _agreement(ds, gt, labs)
    print(f"object pixels with the right class: raw {raw_ok:.3f}, reconciled {lab_ok:.3f}; "
          f"wrong class: raw {raw_bad:.3f}, reconciled {lab_bad:.3f}")
    assert raw_bad > 0.2  # the noise bites
    q = res.summary.quality
    if merge:  # measured: right 0.669 -> 0.913, wrong 0.331 -> 0.077
        assert lab_ok > raw_ok + 0.15 and lab_bad < raw_bad / 2.5
        assert q["labels"]["overall"]["recall"] > q["raw"]["overall"]["recall"] + 0.15
    else:  # the paper's same-class components: measured right 0.669 -> 0.774, wrong 0.331 -> 0.216
        assert lab_ok > raw_ok + 0.07 and lab_bad < raw_bad * 0.75
    assert res.summary.mean_disagreement > 0.3


def test_instance_ids_unique_across_episodes_and_coco_loads(scene_ds: Path, tmp_path: Path) -> None:
    res = run_label(scene_ds, "gt", tmp_path / "rec.json", NOART)
    anns = res.coco["annotations"]
    ds = Dataset(scene_ds)
    ep_of = {i + 1: ds.records[i].episode for i in range(len(ds))}
    ids_by_ep: dict[str, set[int]] = {}
    for a in anns:
        ids_by_ep.setdefault(ep_of[a["image_id"]], set()).add(a["instance_id"])
    assert len(ids_by_ep) == 2
    e0, e1 = ids_by_ep.values()
    assert not (e0 & e1)
    assert len({a["id"] for a in anns}) == len(anns)
    for a in anns:
        assert len(a["class_probs"]) == 7 and abs(sum(a["class_probs"]) - 1) < 1e-4
        assert a["iscrowd"] == 0 and a["area"] > 0 and len(a["bbox"]) == 4
    info = res.coco["info"]
    assert info["version"] and info["config"]["method"] == "reconciliation" and info["config"]["map"]["voxel_size"] == 0.05
    assert all(im["file_name"] == ds.records[im["id"] - 1].rgb for im in res.coco["images"])
    pycoco = pytest.importorskip("pycocotools.coco")
    c = pycoco.COCO(str(res.out))
    a0 = c.loadAnns(c.getAnnIds())[0]
    m = c.annToMask(a0)
    assert m.sum() == a0["area"]
    x, y, w, h = a0["bbox"]
    ys, xs = np.nonzero(m)
    assert (xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1) == (x, y, w, h)


def test_seal_and_self_training(scene_ds: Path, tmp_path: Path) -> None:
    rec = run_label(scene_ds, "gt-noisy:2", tmp_path / "rec.json", NOART)
    seal = run_label(scene_ds, "gt-noisy:2", tmp_path / "seal.json", override(NOART, {"method": "seal"}))
    ra, sa = rec.coco["annotations"], seal.coco["annotations"]
    assert len(ra) == len(sa)
    for a, b in zip(ra, sa):
        assert (a["segmentation"], a["category_id"], a["instance_id"]) == (b["segmentation"], b["category_id"], b["instance_id"])
        assert b["class_probs"][b["category_id"]] == 1.0 and sum(b["class_probs"]) == 1.0
    assert any(max(a["class_probs"]) < 0.99 for a in ra)
    assert rec.coco["info"]["soft_targets"] and not seal.coco["info"]["soft_targets"]
    st = run_label(scene_ds, "gt-noisy:2", tmp_path / "st.json", override(NOART, {"method": "self-training",
                                                                                "self_training_threshold": 0.6}))
    ds = Dataset(scene_ds)
    src = open_source(ds, "gt-noisy:2", None)
    expect = sum(int((src.get(i).scores >= 0.6).sum()) for i in range(len(ds)))
    anns = [a for a in st.coco["annotations"] if not a["iscrowd"]]
    crowd = [a for a in st.coco["annotations"] if a["iscrowd"]]
    assert len(anns) == expect and st.summary.instances is None
    assert len(crowd) == st.summary.ignore_regions and all(0.1 - 1e-6 <= a["score"] < 0.6 for a in crowd)
    assert len({a["instance_id"] for a in anns}) == len(anns)
    assert all(a["score"] >= 0.6 - 1e-6 for a in anns)


def test_map_per_dataset_and_errors(scene_ds: Path, tmp_path: Path) -> None:
    with pytest.raises(OutputExistsError):
        out = tmp_path / "x.json"
        out.write_text("{}")
        run_label(scene_ds, "gt", out, NOART)
    with pytest.raises(InputError, match="no detections named"):
        run_label(scene_ds, "nosuch", tmp_path / "y.json", NOART)
    with pytest.raises(InputError, match="seed"):
        parse_source_name("gt-noisy:abc")
    assert parse_source_name("gt-noisy") == ("gt-noisy", 0) and parse_source_name("gt-noisy:4") == ("gt-noisy", 4)
    with pytest.raises(InputError, match="method"):
        LabelConfig(method="nope")


def test_config_file(tmp_path: Path) -> None:
    p = tmp_path / "c.toml"
    p.write_text('[label]\nmethod = "seal"\ndepth-tolerance = 0.2\n[map]\nvoxel_size = 0.1\n')
    cfg = load_label_config(p)
    assert cfg.method == "seal" and cfg.depth_tolerance == 0.2 and cfg.map.voxel_size == 0.1
    assert cfg.map.erosion_kernel == 7
    p.write_text('min_area = 50\n[map]\nclass_rule = "mean"\n')
    cfg = load_label_config(p)
    assert cfg.min_area == 50 and cfg.map.class_rule == "mean"
    p.write_text("[label]\nbogus = 1\n")
    with pytest.raises(InputError, match="bogus"):
        load_label_config(p)
    p.write_text("[map]\nvoxel_size = -1\n")
    with pytest.raises(InputError, match="voxel_size"):
        load_label_config(p)
    d = LabelConfig().to_dict()
    json.dumps(d)
    assert override(LabelConfig(), d) == LabelConfig()
    assert LabelConfig().min_area_px(240, 320) == 25.0


def test_min_label_score_turns_unsure_instances_into_ignore_regions(scene_ds: Path, tmp_path: Path) -> None:
    ds = Dataset(scene_ds)
    full = run_label(ds, "gt-noisy:1", tmp_path / "all.json", NOART)
    labels = [a for a in full.coco["annotations"] if not a.get("iscrowd")]
    scores = sorted({a["score"] for a in labels})
    assert len(scores) >= 3, "the noisy detections should give instances of different consensus"
    tau = scores[len(scores) // 2]
    part = run_label(ds, "gt-noisy:1", tmp_path / "part.json", dataclasses.replace(NOART, min_label_score=tau))
    kept = [a for a in part.coco["annotations"] if not a.get("iscrowd")]
    key = lambda a: (a["image_id"], a["instance_id"], tuple(a["bbox"]))  # noqa: E731
    # the labels scoring tau or more are exactly those of the unfiltered run, the others are gone
    assert sorted(map(key, kept)) == sorted(key(a) for a in labels if a["score"] >= tau)
    assert all(a["score"] >= tau for a in kept)
    low = [a for a in labels if a["score"] < tau]
    assert low
    demoted = [a for a in part.coco["annotations"] if a.get("from_instance")]
    assert all(a["iscrowd"] == 1 and a["ignore_region"] for a in demoted)
    # every demoted label became a region with its box, except where a kept label already covers it
    regions = {(a["image_id"], a["from_instance"]): a["bbox"] for a in demoted}
    from lookaround_cli.evaluation.label_quality import box_iou_xywh

    uncovered = 0
    for a in low:
        same = [b["bbox"] for b in kept if b["image_id"] == a["image_id"]]
        if same and box_iou_xywh([a["bbox"]], same).max() >= 0.5:
            continue
        uncovered += 1
        assert np.allclose(regions[(a["image_id"], a["instance_id"])], a["bbox"], atol=0.01)
    assert len(demoted) == uncovered > 0
    before = sum(1 for a in full.coco["annotations"] if a.get("iscrowd"))
    assert part.summary.ignore_regions == len(demoted) + before
    assert any("min_label_score" in n and f"{len(demoted)} ignore region" in n for n in part.summary.notes)
    with pytest.raises(InputError, match="min_label_score"):
        LabelConfig(min_label_score=1.5)
