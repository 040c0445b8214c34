"""Background distillation: the starting detector's view is kept where the labels say nothing."""

from __future__ import annotations

import json
import math

import pytest
import torch
import torch.nn.functional as F

from lookaround_cli.detection.checkpoint import read_checkpoint
from lookaround_cli.detection.config import LossConfig, compact_config
from lookaround_cli.detection.distill import Teacher, background_distillation
from lookaround_cli.detection.engine import TrainConfig, train
from lookaround_cli.detection.models import build_detector
from lookaround_cli.detection.train_data import LabelledFrames, LabelSource, collate
from lookaround_cli.detection.train_log import MetricsLog
from lookaround_cli.errors import InputError
from lookaround_cli.io.dataset import Dataset, read_rgb

torch.set_num_threads(1)
CFG = compact_config(min_size=96, max_size=128)


def test_background_distillation_by_hand() -> None:
    t = torch.tensor([[0.5, 0.5, 0.0], [0.2, 0.3, 0.5], [0.1, 0.1, 0.8]])
    logits = torch.log(torch.tensor([[0.25, 0.75, 1e-9], [0.2, 0.3, 0.5], [0.3, 0.3, 0.4]]))
    hard = torch.tensor([0, 0, 2])  # the third proposal is an object: not distilled
    kl0 = 0.5 * math.log(0.5 / 0.25) + 0.5 * math.log(0.5 / 0.75)
    assert float(background_distillation(logits, hard, t)) == pytest.approx((kl0 + 0.0) / 3, abs=1e-6)
    assert float(background_distillation(logits, torch.tensor([1, 2, 2]), t)) == 0.0
    # its gradient pulls the student's background row towards the teacher
    lg = logits.clone().requires_grad_(True)
    background_distillation(lg, hard, t).backward()
    torch.testing.assert_close(lg.grad[0], (F.softmax(logits[0], -1) - t[0]) / 3)


@pytest.fixture(scope="module")
def setup(tiny_finetune):
    return tiny_finetune


def test_teacher_equal_to_student_gives_zero_and_stays_out_of_the_state_dict(setup) -> None:
    _, ds, _ = setup
    data = LabelledFrames([LabelSource(ds, ds / "labels" / "synthetic.json")], CFG.class_names)
    images, targets = collate([data[0], data[1]])
    targets = [{k: v for k, v in t.items() if k != "image_index"} for t in targets]
    torch.manual_seed(0)
    model = build_detector(CFG, LossConfig(distill_weight=1.0)).train()  # frozen BN: train and eval agree
    keys = set(model.state_dict())
    teacher = Teacher(model).attach(model)
    assert set(model.state_dict()) == keys and not any(p.requires_grad for p in teacher.model.parameters())
    torch.manual_seed(1)
    losses = model(images, targets)
    assert float(losses["loss_distill"].detach()) == pytest.approx(0.0, abs=1e-6)
    with torch.no_grad():  # a changed student differs from its teacher
        model.roi_heads.box_predictor.cls_score.bias[1] += 2.0
    torch.manual_seed(1)
    assert float(model(images, targets)["loss_distill"].detach()) > 1e-3
    teacher.detach()
    assert model.roi_heads.teacher is None and "loss_distill" not in model(images, targets)


def _class_prob(model: torch.nn.Module, img: torch.Tensor, boxes: torch.Tensor, k: int) -> float:
    """Mean probability of class k that the box head gives the boxes (xyxy px of ``img``)."""
    model.eval()
    with torch.no_grad():
        il, _ = model.transform([img])
        feats = model.backbone(il.tensors)
        h, w = il.image_sizes[0]
        scale = torch.tensor([w / img.shape[-1], h / img.shape[-2]] * 2)
        rh = model.roi_heads
        f = rh.box_head(rh.box_roi_pool(feats, [boxes * scale], il.image_sizes))
        logits, _ = rh.box_predictor(f)
    return float(F.softmax(logits, -1)[:, k].mean())


def test_a_class_the_labels_never_contain_is_kept(setup) -> None:
    root, ds, ckpt = setup
    lab = json.loads((ds / "labels" / "synthetic.json").read_text())
    k = int(lab["annotations"][0]["category_id"])
    gone = [a for a in lab["annotations"] if int(a["category_id"]) == k]
    lab["annotations"] = [a for a in lab["annotations"] if int(a["category_id"]) != k]
    (ds / "labels" / "without.json").write_text(json.dumps(lab))
    src = [LabelSource.parse(f"{ds}:labels/without.json")]
    runs = {}
    for beta in (0.0, 1.0):
        out = root / f"beta{beta}"
        train(src, out, TrainConfig(epochs=4, batch_size=2, micro_batch=2, workers=0, device="cpu", lr=1e-3, optimizer="adamw",
                                    losses=LossConfig(distill_weight=beta, use_triplet=False)), init_weights=ckpt)
        runs[beta] = out
    names = {int(im["id"]): im["file_name"] for im in lab["images"]}
    a = gone[0]
    img = torch.from_numpy(read_rgb(Dataset(ds).root / names[int(a["image_id"])])).permute(2, 0, 1).float() / 255
    x, y, w, h = a["bbox"]
    boxes = torch.tensor([[x, y, x + w, y + h]])

    def prob(path) -> float:
        m = build_detector(CFG)
        m.load_state_dict(read_checkpoint(path)["model"], strict=False)
        return _class_prob(m, img, boxes, k)

    p0, p_plain, p_distill = prob(ckpt), prob(runs[0.0] / "model.pt"), prob(runs[1.0] / "model.pt")
    # trained as background, the class is unlearnt; with distillation it keeps a good part of its
    # probability (measured at 8 epochs: 0.143 at the start, 1e-4 plain, 0.063 distilled)
    assert p_plain < 0.2 * p0, (p0, p_plain)
    assert p_distill > 0.2 * p0 and p_distill > 10 * p_plain, (p0, p_plain, p_distill)
    rec = MetricsLog.read(runs[1.0] / "metrics.jsonl")[-1]
    assert rec["loss_distill"] > 0 and rec["loss_distill_kl"] > 0


def test_resume_rebuilds_the_teacher_and_from_scratch_is_refused(setup) -> None:
    root, ds, ckpt = setup
    src = [LabelSource.parse(f"{ds}:labels/synthetic.json")]
    cfg = dict(batch_size=2, micro_batch=2, workers=0, device="cpu", lr=1e-3, losses=LossConfig(distill_weight=0.5))
    train(src, root / "a", TrainConfig(epochs=2, **cfg), init_weights=ckpt)
    train(src, root / "b", TrainConfig(epochs=1, **cfg), init_weights=ckpt)
    train(src, root / "b", TrainConfig(epochs=2, **cfg), init_weights=ckpt, resume=True)
    a, b = read_checkpoint(root / "a" / "model.pt")["model"], read_checkpoint(root / "b" / "model.pt")["model"]
    for key in a:
        assert torch.equal(a[key], b[key]), key
    with pytest.raises(InputError, match="needs `init_weights`"):
        train(src, root / "c", TrainConfig(epochs=1, **cfg), model_config=CFG)
