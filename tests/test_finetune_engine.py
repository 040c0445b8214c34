"""Fine-tuning: every loss finite, gradients reach the backbone, outputs, resume determinism, selection."""

from __future__ import annotations

import json

import pytest
import torch

from lookaround_cli.config_override import override
from lookaround_cli.detection.checkpoint import read_checkpoint
from lookaround_cli.detection.config import LossConfig, compact_config
from lookaround_cli.detection.engine import TrainConfig, train
from lookaround_cli.detection.models import build_detector
from lookaround_cli.detection.train_data import LabelledFrames, LabelSource, collate
from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.evaluation.train_validation import HeldOutValidation
from lookaround_cli.detection.train_log import MetricsLog

torch.set_num_threads(1)
CFG = compact_config(min_size=96, max_size=128)
TERMS = ("loss_classifier", "loss_box_reg", "loss_mask", "loss_objectness", "loss_rpn_box_reg", "loss_triplet")


@pytest.fixture(scope="module")
def setup(tiny_finetune):
    return tiny_finetune


def _tiny(**kw) -> TrainConfig:
    base = dict(epochs=1, batch_size=2, micro_batch=2, workers=0, device="cpu", lr=1e-3)
    base.update(kw)
    return TrainConfig(**base)


def test_every_loss_finite_and_gradients_reach_the_backbone(setup):
    root, ds, _ = setup
    data = LabelledFrames([LabelSource(ds, ds / "labels" / "synthetic.json")], CFG.class_names)
    images, targets = collate([data[0], data[1]])  # frames 0 and 1 share instance 1
    torch.manual_seed(0)
    model = build_detector(CFG.replace(frozen_bn=False), LossConfig()).train()
    losses = model(images, [{k: v for k, v in t.items() if k != "image_index"} for t in targets])
    assert set(TERMS) <= set(losses)
    for k in TERMS:
        assert torch.isfinite(losses[k]), k
    terms = model.roi_heads.last_terms
    assert terms["triplet_anchors"] > 0 and terms["loss_triplet"] > 0
    assert abs(float(losses["loss_classifier"].detach()) - (0.3 * terms["loss_cls_hard"] + 0.7 * terms["loss_cls_soft"])) < 1e-5
    first_conv = model.backbone.body["0"][0].weight
    losses["loss_triplet"].backward(retain_graph=True)
    g_trip = first_conv.grad.abs().sum().item()
    assert g_trip > 0, "the triplet loss reaches the first backbone conv"
    model.zero_grad()
    sum(losses.values()).backward()
    assert first_conv.grad.abs().sum() > 0
    assert all(p.grad is not None for n, p in model.named_parameters() if n.startswith("roi_heads.embed_head"))


def test_two_step_finetune_outputs(setup):
    root, ds, ckpt = setup
    out = root / "run"
    res = train([LabelSource.parse(f"{ds}:labels/synthetic.json")], out, _tiny(max_steps=2), init_weights=ckpt)
    assert res.steps == 2 and (out / "model.pt").is_file() and (out / "last.pt").is_file()
    steps = MetricsLog.read(out / "metrics.jsonl")
    assert len(steps) == 2
    for rec in steps:
        for k in TERMS + ("loss_cls_hard", "loss_cls_soft", "loss_total", "images_per_s"):
            assert rec[k] is not None and rec[k] == rec[k], k
    assert (out / "loss_curve.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "metrics.csv").read_text().splitlines()[0].startswith("epoch,step,lr")
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["train"]["lr"] == 1e-3 and cfg["selection"]["rule"] == "last" and cfg["model_config"]["frozen_bn"] is True
    last = read_checkpoint(out / "last.pt")
    assert {"model", "optimizer", "scheduler", "epoch", "config", "model_config"} <= set(last)
    with pytest.raises(OutputExistsError):
        train([LabelSource(ds)], out, _tiny(max_steps=1), init_weights=ckpt)
    # ablation switches: no triplet term, classification == hard CE
    res2 = train([LabelSource.parse(f"{ds}:labels/synthetic.json")], root / "abl",
                 _tiny(max_steps=1, losses=LossConfig(use_soft=False, use_triplet=False)), init_weights=ckpt)
    rec = MetricsLog.read(res2.out_dir / "metrics.jsonl")[0]
    assert rec.get("loss_triplet") is None and abs(rec["loss_classifier"] - rec["loss_cls_hard"]) < 1e-6


def test_resume_reproduces_an_uninterrupted_run(setup):
    root, ds, ckpt = setup
    src = [LabelSource.parse(f"{ds}:labels/synthetic.json")]
    train(src, root / "a", _tiny(epochs=2), init_weights=ckpt)
    train(src, root / "b", _tiny(epochs=1), init_weights=ckpt)
    with pytest.raises(InputError, match="other settings"):
        train(src, root / "b", _tiny(epochs=2, lr=5e-4), init_weights=ckpt, resume=True)
    train(src, root / "b", _tiny(epochs=2), init_weights=ckpt, resume=True)
    a, b = read_checkpoint(root / "a" / "model.pt")["model"], read_checkpoint(root / "b" / "model.pt")["model"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    ea, eb = MetricsLog.read(root / "a" / "epochs.jsonl"), MetricsLog.read(root / "b" / "epochs.jsonl")
    assert [e["epoch"] for e in eb] == [0, 1]
    assert ea[1]["loss_total"] == pytest.approx(eb[1]["loss_total"], abs=1e-9)


def test_best_val_rule(setup):
    root, ds, ckpt = setup
    with pytest.raises(InputError, match="`validation`"):
        train([LabelSource(ds)], root / "v0", _tiny(select="best-val"), init_weights=ckpt)
    res = train([LabelSource(ds)], root / "v", _tiny(epochs=2, select="best-val"), init_weights=ckpt,
                validation=HeldOutValidation([LabelSource(ds)]))
    vals = [h["val_map50"] for h in res.history]
    assert res.selection["rule"] == "best-val" and res.selection["epoch"] == int(max(range(2), key=lambda i: (vals[i], -i)))
    assert (root / "v" / "best.pt").is_file()


def test_config_keys_and_validation(tmp_path):
    from lookaround_cli.config_file import load_config_file

    p = tmp_path / "c.toml"
    p.write_text('[finetune]\noptimizer = "adamw"\nlr = 5e-4\nbrightness = 0.5\nuse-triplet = false\n')
    cfg = override(TrainConfig(), load_config_file(p, "finetune"))
    assert cfg.optimizer == "adamw" and cfg.lr == 5e-4 and cfg.augment.brightness == 0.5 and not cfg.losses.use_triplet
    assert cfg.losses.soft_alpha == 0.7 and cfg.momentum == 0.9 and cfg.epochs == 10 and cfg.batch_size == 16
    with pytest.raises(InputError, match="unknown option"):
        override(TrainConfig(), {"learning_rate": 1})
    with pytest.raises(InputError, match="optimizer"):
        TrainConfig(optimizer="adam").validate()
    with pytest.raises(InputError, match="soft_alpha"):
        TrainConfig(losses=LossConfig(soft_alpha=1.5)).validate()


def test_overwrite_leaves_no_checkpoint_of_the_earlier_run(setup):
    """A run started again with ``overwrite`` must not leave the old run's best.pt beside the new one."""
    root, ds, ckpt = setup
    out = root / "redo"
    train([LabelSource(ds)], out, _tiny(epochs=1, select="best-val"), init_weights=ckpt, validation=HeldOutValidation([LabelSource(ds)]))
    assert (out / "best.pt").is_file()
    train([LabelSource(ds)], out, _tiny(max_steps=1), init_weights=ckpt, overwrite=True)  # select="last": no best.pt
    assert not (out / "best.pt").exists()
    assert (out / "model.pt").is_file() and (out / "last.pt").is_file()
    assert json.loads((out / "config.json").read_text())["selection"]["rule"] == "last"
