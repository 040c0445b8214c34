"""Issue 25: detect says it resumed; Ctrl-C says what was kept; finetune checks its labels before any work."""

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


def run(capsys, *args) -> tuple[int, str]:
    rc = main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out + cap.err


@pytest.fixture(scope="module")
def detector_40(tmp_path_factory):
    """A 40-frame synthetic dataset (two cache chunks of 32 + 8 frames) and a random compact detector."""
    root = tmp_path_factory.mktemp("det40")
    ds = make_synthetic_dataset(root / "ds", frames=40, pseudo_labels=False)
    cfg = compact_config(min_size=96, max_size=128, box_detections_per_img=5)
    torch.manual_seed(0)
    ckpt = save_checkpoint(root / "tiny.pt", model_payload(build_detector(cfg), cfg))
    return root, ds, ckpt


def test_detect_says_that_it_resumed(detector_40, capsys):
    root, ds, ckpt = detector_40
    args = ["detect", ds, "--weights", ckpt, "--precision", "fp32", "--device", "cpu", "--threads", "1"]
    rc, out = run(capsys, *args)
    assert rc == 0 and "resumed" not in out
    chunks = sorted((ds / "detections" / "tiny" / "chunks").iterdir())
    assert len(chunks) == 2
    first = chunks[0].read_bytes()
    chunks[1].unlink()  # as if the run had been interrupted after the first chunk
    meta = json.loads((ds / "detections" / "tiny" / "meta.json").read_text())
    meta["complete"] = False
    (ds / "detections" / "tiny" / "meta.json").write_text(json.dumps(meta))
    rc, out = run(capsys, *args)
    assert rc == 0
    assert "resumed an interrupted run: 32 frames were already done" in out
    assert chunks[0].read_bytes() == first and chunks[1].is_file()
    rc, out = run(capsys, *args)
    assert rc == 0 and "cached: nothing to do" in out and "resumed" not in out


def test_detect_ctrl_c_says_what_is_kept(detector_40, capsys, monkeypatch):
    root, ds, ckpt = detector_40
    import lookaround_cli.detection.cache as cache

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(cache, "run_detection", interrupted)
    rc, out = run(capsys, "detect", ds, "--weights", ckpt, "--detector", "other", "--device", "cpu")
    assert rc == 130
    assert "interrupted" in out and str(ds / "detections" / "other") in out and "rerun the same command to resume" in out


def _ft_args(ds, ckpt, out, labels="labels/synthetic.json"):
    return ["finetune", f"{ds}:{labels}", "--weights", ckpt, "--out", out, "--epochs", "1", "--batch-size", "2",
            "--micro-batch", "2", "--workers", "0", "--max-steps", "1", "--device", "cpu"]


def _relabel(ds, name, change) -> str:
    coco = json.loads((ds / "labels" / "synthetic.json").read_text())
    change(coco)
    (ds / "labels" / name).write_text(json.dumps(coco))
    return f"labels/{name}"


def test_finetune_refuses_labels_for_another_image_size_before_any_work(tiny_finetune, capsys):
    root, ds, ckpt = tiny_finetune

    def double(coco):
        for im in coco["images"]:
            im["width"], im["height"] = 2 * im["width"], 2 * im["height"]

    lab = _relabel(ds, "big.json", double)
    out = root / "ft-big"
    rc, msg = run(capsys, *_ft_args(ds, ckpt, out, lab))
    assert rc == 2
    line = msg.strip().splitlines()[-1]
    assert "big.json" in line and "128x96 in the dataset" in line and "256x192" in line and "Traceback" not in msg
    assert not out.exists()  # nothing left behind: no config.json, no metrics.csv


@pytest.mark.parametrize("change, text", [
    (lambda c: c["images"][0].update(file_name="rgb/999999.png"), "is not a frame of the dataset"),
    (lambda c: c["annotations"][0].update(category_id=77), "unknown category 77"),
    (lambda c: c["annotations"][0].update(image_id=4242), "unknown image 4242"),
    (lambda c: c["images"].append(dict(c["images"][0])), "duplicate image ids"),
    (lambda c: c["annotations"][0]["segmentation"].update(size=[10, 10]), "a mask of 10x10"),
])
def test_finetune_refuses_labels_that_do_not_match_the_dataset(tiny_finetune, capsys, change, text):
    root, ds, ckpt = tiny_finetune
    lab = _relabel(ds, "bad.json", change)
    out = root / "ft-bad"
    rc, msg = run(capsys, *_ft_args(ds, ckpt, out, lab))
    assert rc == 2 and text in msg and "bad.json" in msg
    assert not out.exists()


def test_finetune_refuses_an_out_that_is_an_input(tiny_finetune, capsys):
    root, ds, ckpt = tiny_finetune
    before = sorted(p.name for p in ds.iterdir())
    for out in (ds, ds / "rgb", root):
        rc, msg = run(capsys, *_ft_args(ds, ckpt, out))
        assert rc == 2 and "input" in msg
    assert sorted(p.name for p in ds.iterdir()) == before
    (root / "notes").mkdir()
    (root / "notes" / "mine.txt").write_text("keep")
    rc, msg = run(capsys, *_ft_args(ds, ckpt, root / "notes"), "--overwrite")
    assert rc == 2 and "no lookaround command wrote" in msg
    assert (root / "notes" / "mine.txt").read_text() == "keep" and not (root / "notes" / "config.json").exists()


def test_finetune_ctrl_c_says_how_to_resume(tiny_finetune, capsys, monkeypatch):
    root, ds, ckpt = tiny_finetune
    import lookaround_cli.detection.engine as engine

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(engine, "train", interrupted)
    out = root / "ft-int"
    rc, msg = run(capsys, *_ft_args(ds, ckpt, out))
    assert rc == 130 and "no epoch had finished" in msg
    out.mkdir()  # a run with a finished epoch (as the engine leaves it)
    (out / "config.json").write_text(json.dumps({"train": {}, "model_config": {}}))
    (out / "last.pt").write_bytes(b"x")
    rc, msg = run(capsys, *_ft_args(ds, ckpt, out))
    assert rc == 130 and "rerun with --resume" in msg and str(out / "last.pt") in msg
