"""Ignore regions: background anchors and proposals inside a crowd box are left out of the losses."""

from __future__ import annotations

import json

import pytest
import torch

from lookaround_cli.detection.config import LossConfig, compact_config
from lookaround_cli.detection.ignore import IGNORE_KEY, ignore_background, inside_ignore
from lookaround_cli.detection.models import build_detector
from lookaround_cli.detection.synthetic import make_synthetic_dataset
from lookaround_cli.detection.train_data import LabelledFrames, LabelSource

torch.set_num_threads(1)
CLASSES = ("couch", "potted plant", "bed", "toilet", "tv", "dining table")


def test_inside_ignore_is_intersection_over_the_box_area() -> None:
    ignore = torch.tensor([[0.0, 0.0, 10.0, 10.0]])
    boxes = torch.tensor([
        [2.0, 2.0, 8.0, 8.0],      # fully inside: 1.0
        [5.0, 0.0, 15.0, 10.0],    # half inside: 0.5
        [6.0, 0.0, 16.0, 10.0],    # 0.4 inside
        [-90.0, -90.0, 10.0, 10.0],  # contains the ignore box: 100 / 10000
        [20.0, 20.0, 30.0, 30.0],  # outside
    ])
    assert inside_ignore(boxes, ignore, 0.5).tolist() == [True, True, False, False, False]
    assert inside_ignore(boxes, ignore, 0.01).tolist() == [True, True, True, True, False]
    assert not inside_ignore(boxes, None, 0.5).any() and not inside_ignore(boxes, ignore, None).any()
    labels = torch.tensor([0, 2, 0, 0, -1])
    out = ignore_background(labels, boxes, ignore, 0.5)
    # only background inside the region flips; the object (2) and the already-ignored (-1) stay
    assert out.tolist() == [-1, 2, 0, 0, -1] and labels.tolist() == [0, 2, 0, 0, -1]


@pytest.fixture(scope="module")
def model() -> torch.nn.Module:
    torch.manual_seed(0)
    return build_detector(compact_config(min_size=96, max_size=128)).train()


def _target(ignore: list[list[float]]) -> dict[str, torch.Tensor]:
    m = torch.zeros(1, 96, 128, dtype=torch.uint8)
    m[0, 10:40, 10:40] = 1
    return {"boxes": torch.tensor([[10.0, 10.0, 40.0, 40.0]]), "labels": torch.tensor([1]), "masks": m,
            IGNORE_KEY: torch.tensor(ignore, dtype=torch.float32).reshape(-1, 4)}


def test_rpn_anchors_inside_the_region_are_not_background(model) -> None:
    anchors = [torch.cat([torch.tensor([[10.0, 10.0, 40.0, 40.0], [12.0, 12.0, 38.0, 38.0]]),  # on the object
                          torch.tensor([[70.0, 40.0, 100.0, 70.0], [80.0, 50.0, 95.0, 65.0]]),  # inside the region
                          torch.tensor([[0.0, 60.0, 20.0, 90.0]])])]  # plain background
    stock_labels, _ = type(model.rpn).__mro__[1].assign_targets_to_anchors(model.rpn, anchors, [_target([])])
    labels, _ = model.rpn.assign_targets_to_anchors(anchors, [_target([[65.0, 35.0, 110.0, 80.0]])])
    assert stock_labels[0].tolist() == [1.0, 1.0, 0.0, 0.0, 0.0]
    assert labels[0].tolist() == [1.0, 1.0, -1.0, -1.0, 0.0]
    # one setting for both stages: the RPN follows the box head's loss config, also in a copy
    import copy
    import dataclasses

    twin = copy.deepcopy(model)
    twin.roi_heads.loss_config = dataclasses.replace(twin.roi_heads.loss_config, ignore_iof=None)
    off, _ = twin.rpn.assign_targets_to_anchors(anchors, [_target([[65.0, 35.0, 110.0, 80.0]])])
    assert off[0].tolist() == stock_labels[0].tolist() and model.rpn.ignore_iof == 0.5
    assert set(twin.state_dict()) == set(model.state_dict())


def test_box_head_never_samples_background_inside_the_region(model) -> None:
    g = torch.Generator().manual_seed(0)
    xy = torch.rand(400, 2, generator=g) * torch.tensor([100.0, 70.0])
    wh = 8 + torch.rand(400, 2, generator=g) * 20
    proposals = [torch.cat([xy, xy + wh], 1)]
    region = [[60.0, 20.0, 128.0, 96.0]]
    torch.manual_seed(0)
    props, _, labels, _ = model.roi_heads.select_training_samples([p.clone() for p in proposals], [_target(region)])
    inside = inside_ignore(props[0], torch.tensor(region), 0.5)
    assert (labels[0] > 0).any() and (labels[0] == 0).any()
    assert not ((labels[0] == 0) & inside).any(), "a background proposal inside the ignore region was sampled"
    # without the region, the sampler does take background from there
    torch.manual_seed(0)
    props0, _, labels0, _ = model.roi_heads.select_training_samples([p.clone() for p in proposals], [_target([])])
    assert ((labels0[0] == 0) & inside_ignore(props0[0], torch.tensor(region), 0.5)).any()
    assert model.roi_heads._ignore is None


def test_ignore_boxes_follow_the_resize(model) -> None:
    img = torch.rand(3, 48, 64)  # min_size 96: everything scales by 2
    t = _target([[10.0, 5.0, 30.0, 25.0]])
    t["boxes"] = torch.tensor([[1.0, 2.0, 20.0, 30.0]])
    t["masks"] = torch.zeros(1, 48, 64, dtype=torch.uint8)
    _, out = model.transform([img], [t])
    torch.testing.assert_close(out[0]["boxes"], torch.tensor([[2.0, 4.0, 40.0, 60.0]]))
    torch.testing.assert_close(out[0][IGNORE_KEY], torch.tensor([[20.0, 10.0, 60.0, 50.0]]))


def test_losses_unchanged_without_regions_and_off_switch() -> None:
    """No ignore box, or ignore_iof None: exactly torchvision's sampling and losses."""
    img = torch.rand(3, 96, 128, generator=torch.Generator().manual_seed(3))
    losses = []
    for iof, ignore in ((0.5, []), (None, [[60.0, 20.0, 128.0, 96.0]]), (0.5, [[60.0, 20.0, 128.0, 96.0]])):
        torch.manual_seed(0)
        m = build_detector(compact_config(min_size=96, max_size=128), LossConfig(ignore_iof=iof)).train()
        torch.manual_seed(1)
        losses.append({k: float(v.detach()) for k, v in m([img], [_target(ignore)]).items()})
    assert losses[0] == losses[1]
    assert losses[2]["loss_objectness"] != losses[0]["loss_objectness"]


def test_crowd_annotations_become_ignore_boxes(tmp_path) -> None:
    ds = make_synthetic_dataset(tmp_path / "a", frames=3)
    lab = json.loads((ds / "labels" / "synthetic.json").read_text())
    n_labels = len(lab["annotations"])
    w = lab["images"][0]["width"]
    lab["annotations"].append({"id": 1000, "image_id": lab["images"][0]["id"], "category_id": 1, "iscrowd": 1,
                               "bbox": [5.0, 6.0, 20.0, 10.0], "area": 200.0, "segmentation": [[5, 6, 25, 6, 25, 16, 5, 16]]})
    lab["annotations"].append({"id": 1001, "image_id": lab["images"][1]["id"], "category_id": 1, "iscrowd": 1,
                               "bbox": [w - 10.0, 0.0, 30.0, 10.0], "area": 300.0, "segmentation": []})  # clipped
    (ds / "labels" / "crowd.json").write_text(json.dumps(lab))
    data = LabelledFrames([LabelSource(ds, ds / "labels" / "crowd.json")], CLASSES, augment=None)
    assert data.report.annotations == n_labels and data.report.ignore_regions == 2
    _, t0 = data[0]
    torch.testing.assert_close(t0[IGNORE_KEY], torch.tensor([[5.0, 6.0, 25.0, 16.0]]))
    _, t1 = data[1]
    torch.testing.assert_close(t1[IGNORE_KEY], torch.tensor([[w - 10.0, 0.0, float(w), 10.0]]))
    assert data[2][1][IGNORE_KEY].shape == (0, 4)
    # a horizontal flip moves the region with the image
    from lookaround_cli.detection.train_data import AugmentConfig

    flip = LabelledFrames([LabelSource(ds, ds / "labels" / "crowd.json")], CLASSES,
                          augment=AugmentConfig(brightness=0, contrast=0, saturation=0, hue=0, hflip=1.0))
    _, f0 = flip[0]
    torch.testing.assert_close(f0[IGNORE_KEY], torch.tensor([[w - 25.0, 6.0, w - 5.0, 16.0]]))
