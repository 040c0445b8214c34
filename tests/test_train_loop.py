"""The fine-tuning stages: train_one_epoch, evaluate, checkpoint selection, callbacks, held-out validation."""

from __future__ import annotations

import json

import pytest
import torch
from torch import nn

from lookaround_cli.detection.checkpoint import read_checkpoint, save_checkpoint
from lookaround_cli.detection.engine import TrainConfig, train
from lookaround_cli.detection.train_data import LabelSource
from lookaround_cli.detection.train_log import MetricsLog, TrainCallback
from lookaround_cli.detection.train_loop import StepSettings, evaluate, select_checkpoint, train_one_epoch, update_best
from lookaround_cli.errors import InputError
from lookaround_cli.evaluation.train_validation import HeldOutValidation

torch.set_num_threads(1)


class _Quadratic(nn.Module):
    """loss_fit = sum over the batch of (w - v)^2, loss_reg = 0.1 |w| for images holding the value v."""

    def __init__(self, w: float) -> None:
        super().__init__()
        self.w = nn.Parameter(torch.tensor(w))

    def forward(self, images, targets):
        v = torch.stack([im.flatten()[0] for im in images])
        return {"loss_fit": ((self.w - v) ** 2).sum(), "loss_reg": 0.1 * self.w.abs()}


def _loader(values: list[list[float]]) -> list:
    return [([torch.full((1, 2, 2), v) for v in mb], [{"image_index": torch.tensor(0)} for _ in mb]) for mb in values]


def test_train_one_epoch_accumulates_and_returns_the_losses():
    batches = [[1.0], [2.0, 3.0], [4.0], [5.0], [6.0]]  # accum 2: steps of micro-batches (0,1), (2,3), (4)
    model = _Quadratic(0.5)
    opt = torch.optim.SGD(model.parameters(), lr=0.01)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 1.0)
    recs: list[dict] = []
    res = train_one_epoch(model, _loader(batches), opt, sched, torch.device("cpu"), epoch=3, step=7,
                          settings=StepSettings(accum=2), on_step=recs.append)
    assert (res.steps, res.step, res.stopped, res.images) == (3, 10, False, 6)
    assert [r["step"] for r in recs] == [8, 9, 10] and all(r["epoch"] == 3 for r in recs)
    assert [r["images"] for r in recs] == [3, 2, 1]
    # the same steps by hand: gradient of the mean of the group's micro-batch losses, then SGD
    w, expect = 0.5, []
    for group in ([[1.0], [2.0, 3.0]], [[4.0], [5.0]], [[6.0]]):
        fits = [sum((w - v) ** 2 for v in mb) for mb in group]
        expect.append({"loss_fit": sum(fits) / len(group), "loss_reg": 0.1 * abs(w),
                       "loss_total": sum(f + 0.1 * abs(w) for f in fits) / len(group)})
        grad = sum(sum(2 * (w - v) for v in mb) + 0.1 for mb in group) / len(group)
        w -= 0.01 * grad
    assert float(model.w.detach()) == pytest.approx(w, abs=1e-6)
    for rec, exp in zip(recs, expect):
        for k, v in exp.items():
            assert rec[k] == pytest.approx(v, abs=1e-5), k
    for k in ("loss_fit", "loss_reg", "loss_total"):
        assert res.losses[k] == pytest.approx(sum(r[k] for r in recs) / 3, abs=1e-12)


def test_train_one_epoch_stops_at_max_steps_and_refuses_a_diverged_loss():
    model = _Quadratic(0.5)
    opt = torch.optim.SGD(model.parameters(), lr=0.01)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 1.0)
    res = train_one_epoch(model, _loader([[1.0]] * 5), opt, sched, torch.device("cpu"), 0, 4,
                          StepSettings(accum=1, max_steps=6))
    assert (res.steps, res.step, res.stopped) == (2, 6, True)
    with pytest.raises(InputError, match="diverged at epoch 2, step 1"):
        train_one_epoch(model, _loader([[float("inf")]]), opt, sched, torch.device("cpu"), 1, 0)


def test_evaluate_runs_without_gradients_and_restores_the_mode():
    seen: list = []

    def validation(model, class_names, device, bf16, batch):
        seen.append((model.training, torch.is_grad_enabled(), tuple(class_names), batch))
        return {"map50": 0.25, "per_source": []}

    model = _Quadratic(0.0).train()
    assert evaluate(model, validation, ("a", "b"), torch.device("cpu"), False, 3)["map50"] == 0.25
    assert seen == [(False, False, ("a", "b"), 3)] and model.training and torch.is_grad_enabled()


def test_selection_picks_the_first_best_epoch(tmp_path):
    best = {"rule": "best-val", "epoch": None, "val_map50": None}
    chosen = []
    for epoch, m in enumerate([0.2, None, 0.5, 0.5, 0.1]):
        best, improved = update_best(best, "best-val", epoch, m)
        chosen.append(improved)
    assert best == {"rule": "best-val", "epoch": 2, "val_map50": 0.5} and chosen == [True, False, True, False, False]
    assert update_best({"rule": "last", "epoch": None, "val_map50": None}, "last", 0, 0.9)[1] is False
    save_checkpoint(tmp_path / "last.pt", {"epoch": 5, "tag": "last"})
    ckpt, sel = select_checkpoint(tmp_path / "last.pt", tmp_path / "best.pt", "best-val", best)
    assert ckpt["tag"] == "last" and sel == {"rule": "last", "epoch": 4}  # no best.pt: the last epoch
    save_checkpoint(tmp_path / "best.pt", {"epoch": 3, "tag": "best"})
    ckpt, sel = select_checkpoint(tmp_path / "last.pt", tmp_path / "best.pt", "best-val", best)
    assert ckpt["tag"] == "best" and sel == {"rule": "best-val", "epoch": 2, "val_map50": 0.5}


class _Recorder(TrainCallback):
    def __init__(self, out) -> None:
        self.out, self.starts, self.steps, self.epochs = out, [], [], []

    def on_start(self, info):
        self.starts.append(info)

    def on_step(self, rec):
        self.steps.append(rec)

    def on_epoch(self, rec):
        # called after the epoch's checkpoint and log records are written
        self.epochs.append((rec, int(read_checkpoint(self.out / "last.pt")["epoch"]),
                            len(MetricsLog.read(self.out / "epochs.jsonl"))))


def test_a_callback_receives_every_step_and_epoch(tiny_finetune):
    root, ds, ckpt = tiny_finetune
    out = root / "cb"
    cb = _Recorder(out)
    progress: list = []
    cfg = TrainConfig(epochs=2, batch_size=2, micro_batch=2, workers=0, device="cpu", lr=1e-3)
    res = train([LabelSource.parse(f"{ds}:labels/synthetic.json")], out, cfg, init_weights=ckpt, callbacks=[cb],
                on_step=progress.append)
    assert len(cb.starts) == 1 and cb.starts[0]["epochs"] == 2 and cb.starts[0]["total_steps"] == res.steps == 4
    assert [r["step"] for r in cb.steps] == [1, 2, 3, 4]
    assert cb.steps == MetricsLog.read(out / "metrics.jsonl")
    assert [(r["epoch"], saved, logged) for r, saved, logged in cb.epochs] == [(0, 1, 1), (1, 2, 2)]
    assert [r for r, _, _ in cb.epochs] == res.history
    assert [(p["step"], p["total_steps"], p["epochs"]) for p in progress] == [(1, 4, 2), (2, 4, 2), (3, 4, 2), (4, 4, 2)]


class _Oracle(nn.Module):
    """A 'detector' that answers each image with the given boxes (xyxy) and labels."""

    def __init__(self, answers: list[tuple[list[list[float]], list[int]]]) -> None:
        super().__init__()
        self.answers = list(answers)

    def forward(self, images):
        outs = []
        for _ in images:
            boxes, labels = self.answers.pop(0)
            outs.append({"boxes": torch.tensor(boxes, dtype=torch.float32).reshape(-1, 4),
                         "scores": torch.ones(len(labels)), "labels": torch.tensor(labels, dtype=torch.int64)})
        return outs


def test_held_out_validation_scores_the_thinned_images(tiny_finetune):
    root, ds, _ = tiny_finetune
    gt = json.loads((ds / "annotations" / "ground_truth.json").read_text())
    names = [c["name"] for c in sorted(gt["categories"], key=lambda c: c["id"])]
    val = HeldOutValidation([LabelSource(ds)], max_images=2)  # 4 images, evenly: the 1st and the 3rd
    assert list(val.sources) == [LabelSource(ds)]

    def answer(image: dict) -> tuple[list[list[float]], list[int]]:
        anns = [a for a in gt["annotations"] if a["image_id"] == image["id"]]
        return ([[a["bbox"][0], a["bbox"][1], a["bbox"][0] + a["bbox"][2], a["bbox"][1] + a["bbox"][3]] for a in anns],
                [names.index(next(c["name"] for c in gt["categories"] if c["id"] == a["category_id"])) + 1 for a in anns])

    perfect = _Oracle([answer(gt["images"][0]), answer(gt["images"][2])])
    res = evaluate(perfect, val, names, torch.device("cpu"), False, 1)
    assert res["map50"] == pytest.approx(1.0) and len(res["per_source"]) == 1 and not perfect.answers
    blind = _Oracle([([], [])] * 2)
    assert evaluate(blind, val, names, torch.device("cpu"), False, 2)["map50"] == 0.0
    with pytest.raises(InputError, match="validation labels not found"):
        HeldOutValidation([LabelSource(ds, ds / "labels" / "missing.json")])


def test_finetune_val_wires_the_held_out_validation(tiny_finetune):
    from lookaround_cli.cli.app import main

    root, ds, ckpt = tiny_finetune
    out = root / "cli-val"
    assert main(["finetune", f"{ds}:labels/synthetic.json", "--weights", str(ckpt), "--out", str(out), "--epochs", "2",
                 "--batch-size", "2", "--micro-batch", "2", "--workers", "0", "--device", "cpu", "--threads", "1",
                 "--val", str(ds), "--val-max-images", "2", "--select", "best-val"]) == 0
    epochs = MetricsLog.read(out / "epochs.jsonl")
    assert [len(e["val"]) for e in epochs] == [1, 1] and all(0.0 <= e["val_map50"] <= 1.0 for e in epochs)
    cfg = json.loads((out / "config.json").read_text())
    best = max(range(2), key=lambda i: (epochs[i]["val_map50"], -i))
    assert cfg["selection"] == {"rule": "best-val", "epoch": best, "val_map50": epochs[best]["val_map50"]}
    assert cfg["train"]["val_sources"] == [{"dataset": str(ds), "labels": None}]
