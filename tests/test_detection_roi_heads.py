"""ProbRoIHeads gives the stock torchvision outputs, plus probability rows and box features."""

from __future__ import annotations

import pytest
import torch

from lookaround_cli.detection.config import compact_config, default_config
from lookaround_cli.detection.models import build_detector, build_stock_model
from lookaround_cli.detection.roi_heads import ProbRoIHeads

torch.set_num_threads(1)


@pytest.mark.parametrize("cfg", [
    compact_config(min_size=96, max_size=128, frozen_bn=False),
    default_config("r50", min_size=96, max_size=128, frozen_bn=False),
    default_config("r50v2", min_size=96, max_size=128, frozen_bn=False, box_score_thresh=0.1),
], ids=["compact", "r50", "r50v2"])
def test_same_outputs_as_stock_roi_heads(cfg):
    torch.manual_seed(0)
    stock = build_stock_model(cfg).eval()
    ours = build_detector(cfg).eval()
    assert isinstance(ours.roi_heads, ProbRoIHeads)
    res = ours.load_state_dict(stock.state_dict(), strict=False)
    assert not res.unexpected_keys and all(".embed_head." in k for k in res.missing_keys)
    g = torch.Generator().manual_seed(1)
    n_img = 2 if cfg.arch == "maskrcnn_mobilenet_v3_fpn" else 1  # keep the ResNet50 cases cheap
    images = [torch.rand(3, 96, 128, generator=g) for _ in range(n_img)]
    with torch.no_grad():
        a, b = stock(images), ours(images)
    for ra, rb in zip(a, b):
        assert len(ra["boxes"]) > 0
        for k in ("boxes", "scores", "labels", "masks"):
            assert torch.equal(ra[k], rb[k]), k
        n, k1 = rb["class_probs"].shape
        assert n == len(rb["boxes"]) and k1 == cfg.num_classes + 1
        torch.testing.assert_close(rb["class_probs"].sum(1), torch.ones(n), atol=1e-5, rtol=0)
        torch.testing.assert_close(rb["class_probs"].gather(1, rb["labels"][:, None])[:, 0], rb["scores"], atol=0, rtol=0)
        dim = 1024 if cfg.arch != "maskrcnn_mobilenet_v3_fpn" else cfg.box_representation
        assert rb["features"].shape == (n, dim)
        assert rb["proposal_index"].shape == (n,)


def test_rows_come_from_the_proposal():
    """Detections of one proposal (several classes above threshold) share its row and feature."""
    torch.manual_seed(0)
    cfg = compact_config(min_size=96, max_size=128, box_score_thresh=0.05, box_detections_per_img=400)
    model = build_detector(cfg).eval()
    with torch.no_grad():  # two classes almost tied everywhere: each proposal yields both
        cls = model.roi_heads.box_predictor.cls_score
        cls.weight.zero_()
        cls.bias.copy_(torch.tensor([0.0, 2.0, 1.9, -5.0, -5.0, -5.0, -5.0]))
        out = model([torch.rand(3, 96, 128)])[0]
    idx = out["proposal_index"]
    shared = [(i, j) for i in range(len(idx)) for j in range(i + 1, len(idx)) if idx[i] == idx[j]]
    assert shared
    for i, j in shared[:10]:
        assert torch.equal(out["class_probs"][i], out["class_probs"][j])
        assert torch.equal(out["features"][i], out["features"][j])
        assert out["labels"][i] != out["labels"][j]
