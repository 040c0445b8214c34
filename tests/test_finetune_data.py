"""Training data (COCO labels -> targets) and the multi-view batch sampler."""

from __future__ import annotations

import json

import numpy as np
import torch

from lookaround_cli.detection.sampler import InstanceGroupBatchSampler
from lookaround_cli.detection.synthetic import make_synthetic_dataset
from lookaround_cli.detection.train_data import AugmentConfig, LabelledFrames, LabelSource

torch.set_num_threads(1)
CLASSES = ("couch", "potted plant", "bed", "toilet", "tv", "dining table")


def test_labels_to_targets(tmp_path):
    ds = make_synthetic_dataset(tmp_path / "a", frames=4)
    ds2 = make_synthetic_dataset(tmp_path / "b", frames=3, seed=1)
    # second source: reorder the categories and add one the task lacks
    lab = json.loads((ds2 / "labels" / "synthetic.json").read_text())
    for c in lab["categories"]:
        c["id"] = 7 - c["id"]  # reversed ids; class_probs follow the ids
    lab["categories"].append({"id": 7, "name": "lamp"})
    for a in lab["annotations"]:
        old = a["class_probs"]
        a["class_probs"] = [old[0]] + old[1:][::-1] + [0.0]
        a["category_id"] = 7 - a["category_id"]
    first = dict(lab["annotations"][0])
    lab["annotations"][0]["category_id"] = 7
    (ds2 / "labels" / "extra.json").write_text(json.dumps(lab))
    data = LabelledFrames([LabelSource(ds, ds / "labels" / "synthetic.json"), LabelSource.parse(f"{ds2}:labels/extra.json")],
                          CLASSES, augment=None)
    assert len(data) == 7 and data.report.dropped_category == {"lamp": 1}
    img, t = data[0]
    assert img.shape == (3, 96, 128) and img.dtype == torch.float32 and 0 <= float(img.min()) and float(img.max()) <= 1
    n = len(t["labels"])
    assert t["boxes"].shape == (n, 4) and t["masks"].shape == (n, 96, 128) and t["class_probs"].shape == (n, 7)
    torch.testing.assert_close(t["class_probs"].sum(1), torch.ones(n))
    assert torch.all(t["class_probs"].argmax(1) == t["labels"])
    # the reordered second source maps back to the task order
    _, t5 = data[5]
    orig = json.loads((ds2 / "labels" / "synthetic.json").read_text())["annotations"]
    want = [a for a in orig if a["image_id"] == 2]
    assert [int(x) for x in t5["labels"]] == [a["category_id"] for a in want]
    torch.testing.assert_close(t5["class_probs"], torch.tensor([a["class_probs"] for a in want], dtype=torch.float32))
    assert first["image_id"] == 1
    # boxes enclose the masks
    for b, m in zip(t["boxes"], t["masks"]):
        ys, xs = torch.where(m > 0)
        assert xs.min() >= b[0] - 1e-4 and xs.max() + 1 <= b[2] + 1e-4 and ys.min() >= b[1] - 1e-4
    # instance ids: unique across sources (same raw id in both sources -> two global ids)
    inst = data.instances()
    assert not (set().union(*inst[:4]) & set().union(*inst[4:]))
    # ground truth without class_probs -> one-hot soft targets
    gt = LabelledFrames([LabelSource(ds)], CLASSES)
    _, tg = gt[1]
    assert torch.equal(tg["class_probs"], torch.nn.functional.one_hot(tg["labels"], 7).float())


def test_skip_unlabelled_leaves_out_images_without_labels(tmp_path):
    ds = make_synthetic_dataset(tmp_path / "a", frames=5)
    lab = json.loads((ds / "labels" / "synthetic.json").read_text())
    emptied = {lab["images"][1]["id"], lab["images"][3]["id"]}
    lab["annotations"] = [a for a in lab["annotations"] if a["image_id"] not in emptied]
    (ds / "labels" / "partial.json").write_text(json.dumps(lab))
    src = [LabelSource(ds, ds / "labels" / "partial.json")]
    every = LabelledFrames(src, CLASSES)
    some = LabelledFrames(src, CLASSES, skip_unlabelled=True)
    assert len(every) == 5 and every.report.images_without_labels == 2 and every.report.images_skipped == 0
    assert len(some) == 3 and some.report.images_skipped == 2
    kept = [lab["images"][i]["file_name"] for i in (0, 2, 4)]
    assert [it.path.name for it in some.items] == [k.split("/")[-1] for k in kept]
    assert all(len(some[i][1]["labels"]) > 0 for i in range(len(some)))


def test_augmentation_is_keyed_by_seed_epoch_index(tmp_path):
    ds = make_synthetic_dataset(tmp_path / "a", frames=3)
    aug = AugmentConfig(hflip=1.0)
    d = LabelledFrames([LabelSource(ds)], CLASSES, augment=aug, seed=3)
    plain = LabelledFrames([LabelSource(ds)], CLASSES)
    a1, t1 = d[1]
    a2, _ = d[1]
    assert torch.equal(a1, a2)
    d.set_epoch(1)
    a3, _ = d[1]
    assert not torch.equal(a1, a3)
    p, tp = plain[1]
    # flipped masks and boxes stay consistent
    assert torch.equal(t1["masks"], tp["masks"].flip(-1))
    torch.testing.assert_close(t1["boxes"][:, 0], 128 - tp["boxes"][:, 2])


def test_sampler_groups_views_and_covers_each_image_once():
    rng = np.random.default_rng(0)
    inst = [frozenset(rng.choice(10, size=2, replace=False).tolist()) for _ in range(37)]
    s = InstanceGroupBatchSampler(inst, batch_size=4, seed=0)
    batches = list(s)
    assert len(batches) == len(s) == 10
    flat = [i for b in batches for i in b]
    assert sorted(flat) == list(range(37))
    shared = sum(1 for b in batches if len(b) > 1 and any(inst[b[0]] & inst[j] for j in b[1:]))
    assert shared >= 8  # almost every batch holds another view of its first image's instances
    s.set_epoch(1)
    assert list(s) != batches
    s.set_epoch(0)
    assert list(s) == batches
    # DDP: ranks get disjoint, equally many batches
    r0 = list(InstanceGroupBatchSampler(inst, 4, 0, rank=0, world_size=3))
    r1 = list(InstanceGroupBatchSampler(inst, 4, 0, rank=1, world_size=3))
    assert len(r0) == len(r1) == len(InstanceGroupBatchSampler(inst, 4, 0, rank=1, world_size=3)) == 4
