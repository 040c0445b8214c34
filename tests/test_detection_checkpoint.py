"""Checkpoints: safe loading, round trip, stock state dicts, head re-indexing, offline hub error."""

from __future__ import annotations

import pickle

import pytest
import torch

from lookaround_cli.detection.checkpoint import (
    build_from_weights, export_checkpoint, load_weights, model_payload, read_checkpoint, save_checkpoint,
    subset_class_heads,
)
from lookaround_cli.detection.class_map import ClassMap
from lookaround_cli.detection.config import compact_config
from lookaround_cli.detection.models import build_detector, build_stock_model
from lookaround_cli.errors import InputError

torch.set_num_threads(1)
CFG = compact_config(min_size=64, max_size=96)


def test_round_trip_half_and_stock(tmp_path):
    torch.manual_seed(0)
    model = build_detector(CFG).eval()
    p = save_checkpoint(tmp_path / "m.pt", model_payload(model, CFG))
    loaded = load_weights(p)
    assert loaded.model_config == CFG and len(loaded.sha256) == 64
    m2 = build_from_weights(loaded)
    for (k, a), b in zip(model.state_dict().items(), m2.state_dict().values()):
        assert torch.equal(a, b), k
    full = save_checkpoint(tmp_path / "full.pt", model_payload(model, CFG, optimizer={"state": {}}, training={"epochs": 1}))
    ph = export_checkpoint(full, tmp_path / "h.pt", half=True)
    exported = read_checkpoint(ph)
    assert "optimizer" not in exported and exported["training"] == {"epochs": 1} and exported["stored_dtype"] == "float16"
    assert ph.stat().st_size < 0.6 * p.stat().st_size
    m3 = build_from_weights(load_weights(ph))
    w = "roi_heads.box_predictor.cls_score.weight"
    torch.testing.assert_close(m3.state_dict()[w], model.state_dict()[w], atol=1e-3, rtol=1e-2)
    # a plain torchvision state dict (stock heads, no projection head) loads with --arch and class names
    stock = build_stock_model(CFG)
    torch.save(stock.state_dict(), tmp_path / "stock.pt")
    lw = load_weights(tmp_path / "stock.pt", arch="compact", class_names=CFG.class_names)
    build_from_weights(lw)
    with pytest.raises(InputError, match="class names"):
        load_weights(tmp_path / "stock.pt", arch="compact")


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_unsafe_and_broken_files(tmp_path):
    bad = tmp_path / "evil.pt"
    with open(bad, "wb") as f:
        pickle.dump({"model": object()}, f)
    with pytest.raises(InputError):
        load_weights(bad)
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(InputError):
        load_weights(tmp_path / "junk.pt")
    with pytest.raises(InputError, match="not found"):
        load_weights(tmp_path / "missing.pt")


def test_other_class_count_is_a_clear_error(tmp_path):
    cfg3 = CFG.replace(class_names=("couch", "bed", "tv"))
    save_checkpoint(tmp_path / "m3.pt", model_payload(build_detector(cfg3), cfg3))
    lw = load_weights(tmp_path / "m3.pt")
    lw.model_config = CFG  # pretend it is a six-class model
    with pytest.raises(InputError, match="shape"):
        build_from_weights(lw)


def test_subset_class_heads_keeps_pretrained_rows():
    src = CFG.replace(class_names=("person", "couch", "cat", "tv"))
    dst = CFG.replace(class_names=("couch", "tv", "bed"))
    s = build_detector(src).state_dict()
    own = build_detector(dst).state_dict()
    out = subset_class_heads(s, ClassMap.from_names(src.class_names, dst.class_names), own)
    w = "roi_heads.box_predictor.cls_score.weight"
    assert torch.equal(out[w][0], s[w][0]) and torch.equal(out[w][1], s[w][2]) and torch.equal(out[w][2], s[w][4])
    assert torch.equal(out[w][3], own[w][3])  # bed: no source row
    b = "roi_heads.box_predictor.bbox_pred.weight"
    assert torch.equal(out[b][4:8], s[b][8:12])
    m = "roi_heads.mask_predictor.mask_fcn_logits.weight"
    assert out[m].shape == own[m].shape


def test_default_weights_offline_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))

    def no_network(*a, **k):
        raise OSError("Temporary failure in name resolution")

    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", no_network)
    with pytest.raises(InputError, match="offline"):
        load_weights("DEFAULT", arch="r50")
    with pytest.raises(InputError, match="no COCO weights"):
        load_weights("DEFAULT", arch="compact")
