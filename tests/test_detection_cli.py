"""The detect / finetune / eval commands end to end on a tiny synthetic dataset."""

from __future__ import annotations

import json

import pytest
import torch

from lookaround_cli.cli.app import main
from lookaround_cli.detection.checkpoint import model_payload, save_checkpoint
from lookaround_cli.detection.config import compact_config
from lookaround_cli.detection.models import build_detector
from lookaround_cli.detection.synthetic import make_synthetic_dataset

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    ds = make_synthetic_dataset(root / "ds", frames=4)
    cfg = compact_config(min_size=96, max_size=128, box_detections_per_img=10)
    torch.manual_seed(0)
    ckpt = save_checkpoint(root / "tiny.pt", model_payload(build_detector(cfg), cfg))
    return root, ds, ckpt


def test_detect_eval_finetune(setup, capsys):
    root, ds, ckpt = setup
    assert main(["detect", str(ds), "--weights", str(ckpt), "--precision", "fp32", "--device", "cpu"]) == 0
    meta = json.loads((ds / "detections" / "tiny" / "meta.json").read_text())
    assert meta["complete"] and meta["frame_count"] == 4
    assert main(["detect", str(ds), "--weights", str(ckpt), "--precision", "fp32", "--device", "cpu"]) == 0
    assert "cached" in capsys.readouterr().err
    # --score-thresh changes the key: refused without --overwrite
    assert main(["detect", str(ds), "--weights", str(ckpt), "--precision", "fp32", "--score-thresh", "0.5"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["eval", "--weights", str(ckpt), "--dataset", str(ds), "--precision", "fp32", "--device", "cpu"]) == 0
    rep = ds / "reports" / "eval-tiny"
    assert json.loads((rep / "metrics.json").read_text())["boxes"]["num_gt"] > 0
    assert (rep / "ap_per_class.png").is_file() and (rep / "pr_curves.png").is_file()
    out = root / "pl-eval"
    assert main(["eval", "--gt", str(ds / "annotations" / "ground_truth.json"), "--pred", str(ds / "labels" / "synthetic.json"),
                 "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["labels"]["overall"]["precision"] == 1.0 and m["boxes"]["map50"] == pytest.approx(1.0)
    assert main(["eval", "--pred", str(out / "metrics.json")]) == 2
    ft = root / "ft"
    args = ["finetune", f"{ds}:labels/synthetic.json", "--weights", str(ckpt), "--out", str(ft), "--epochs", "1",
            "--batch-size", "2", "--micro-batch", "2", "--workers", "0", "--max-steps", "1", "--device", "cpu"]
    assert main(args) == 0
    assert (ft / "model.pt").is_file()
    assert main(args) == 2 and "--resume" in capsys.readouterr().err
    # the fine-tuning additions' switches reach the recorded config
    ft2 = root / "ft2"
    assert main([*args[:5], str(ft2), *args[6:], "--distill", "0.5", "--no-ignore-regions"]) == 0
    losses = json.loads((ft2 / "config.json").read_text())["train"]["losses"]
    assert losses["distill_weight"] == 0.5 and losses["ignore_iof"] is None
    assert main([*args[:5], str(root / "ft3"), *args[6:], "--ignore-iof", "0.3", "--no-ignore-regions"]) == 2
    assert "--no-ignore-regions" in capsys.readouterr().err
    assert main(["detect", str(ds), "--weights", str(ft / "model.pt"), "--detector", "ft", "--precision", "fp32"]) == 0


def test_offline_default_weights(setup, capsys, monkeypatch, tmp_path):
    root, ds, _ = setup
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path))
    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", lambda *a, **k: (_ for _ in ()).throw(OSError("offline")))
    assert main(["detect", str(ds), "--weights", "DEFAULT"]) == 2
    err = capsys.readouterr().err
    assert "offline?" in err and "Traceback" not in err
