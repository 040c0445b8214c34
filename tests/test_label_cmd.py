"""``lookaround label`` end to end on a small synthetic dataset."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lookaround_cli.cli.app import main
from lookaround_cli.labeling.synthetic import write_box_dataset


@pytest.fixture(scope="module")
def small_ds(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("labelcmd") / "ds"
    write_box_dataset(root, episodes=1, frames=10, width=160, height=120, seed=4)
    return root


def test_label_cli_end_to_end(small_ds: Path, capsys) -> None:
    cfg = small_ds.parent / "label.toml"
    cfg.write_text("[label]\nviz_samples = 2\n[map]\nmin_instance_voxels = 5\n")
    rc = main(["label", str(small_ds), "--detections", "gt-noisy:3", "--method", "reconciliation", "--config", str(cfg)])
    assert rc == 0
    out = small_ds / "labels" / "reconciliation.json"
    coco = json.loads(out.read_text())
    info = coco["info"]
    assert info["method"] == "reconciliation" and info["version"] and info["tool"].startswith("lookaround ")
    assert info["config"]["viz_samples"] == 2 and info["config"]["map"]["min_instance_voxels"] == 5
    assert info["detections"]["name"] == "gt-noisy:3" and "summary" in info
    assert len(coco["images"]) == 10 and coco["annotations"]
    maps = small_ds / "maps" / "reconciliation"
    for f in ("voxel_map.npz", "voxels_class.ply", "voxels_instance.ply", "voxels_disagreement.ply",
              "disagreement_topdown.png", "occupancy.png", "instances.json"):
        assert (maps / f).is_file(), f
    assert len(list((maps / "samples").glob("*.png"))) == 2
    assert (small_ds / "labels" / "reconciliation.summary.json").is_file()
    text = capsys.readouterr()
    assert "pseudo-labels" in text.out + text.err and "precision" in text.out + text.err
    # The output exists now: refused without --overwrite, one line, exit code 2.
    rc = main(["label", str(small_ds), "--detections", "gt", "--method", "reconciliation"])
    err = capsys.readouterr().err
    assert rc == 2 and "--overwrite" in err and "Traceback" not in err


def test_label_cli_methods_and_out_outside_dataset(small_ds: Path, tmp_path: Path) -> None:
    out = tmp_path / "st.json"
    assert main(["label", str(small_ds), "-d", "gt", "-m", "self-training", "--out", str(out), "--no-artefacts"]) == 0
    coco = json.loads(out.read_text())
    assert coco["info"]["method"] == "self-training" and coco["info"]["soft_targets"] is False
    assert not (tmp_path / "st_maps").exists()
    out2 = tmp_path / "seal.json"
    assert main(["label", str(small_ds), "-d", "gt", "-m", "seal", "--out", str(out2)]) == 0
    assert (tmp_path / "seal_maps" / "voxels_class.ply").is_file()
    rows = json.loads((tmp_path / "seal_maps" / "instances.json").read_text())["instances"]
    assert rows and all(0.3 <= r["view_support"] <= 1 for r in rows)  # gt detections support every instance
    out3 = tmp_path / "all.json"
    assert main(["label", str(small_ds), "-d", "gt", "--min-view-support", "0", "--out", str(out3), "--no-artefacts"]) == 0
    assert json.loads(out3.read_text())["info"]["config"]["min_view_support"] == 0.0
    assert json.loads(out3.read_text())["info"]["config"]["ignore_score_threshold"] == 0.1  # the default
    for flags, want in ((["--ignore-from", "0.25"], 0.25), (["--no-ignore"], None)):
        out4 = tmp_path / "ign.json"
        assert main(["label", str(small_ds), "-d", "gt", "--out", str(out4), "--no-artefacts", "--overwrite", *flags]) == 0
        assert json.loads(out4.read_text())["info"]["config"]["ignore_score_threshold"] == want
    # gt detections: every instance has probability 1 of its class, so 1.0 keeps every label (those of the
    # last run above, which differs only in its ignore regions) and demotes none
    out5 = tmp_path / "score.json"
    assert main(["label", str(small_ds), "-d", "gt", "--out", str(out5), "--no-artefacts", "--min-label-score", "1.0"]) == 0
    doc5 = json.loads(out5.read_text())
    assert doc5["info"]["config"]["min_label_score"] == 1.0
    boxes = lambda doc: [(a["image_id"], a["instance_id"], a["bbox"]) for a in doc["annotations"] if not a.get("iscrowd")]  # noqa: E731
    assert boxes(doc5) == boxes(json.loads(out4.read_text())) and boxes(doc5)
    assert not any(a.get("from_instance") for a in doc5["annotations"])


def test_label_cli_errors(small_ds: Path, capsys) -> None:
    assert main(["label", str(small_ds), "-d", "gt", "-m", "bogus", "--out", "labels/x.json"]) == 2
    assert "method" in capsys.readouterr().err
    assert main(["label", str(small_ds), "-d", "detector-x", "--out", "labels/y.json"]) == 2
    assert "no detections named" in capsys.readouterr().err
    assert main(["label", str(small_ds.parent / "missing"), "-d", "gt"]) == 2
    assert main(["label", str(small_ds), "-d", "gt", "--ignore-from", "0.2", "--no-ignore", "--out", "labels/z.json"]) == 2
    assert "--no-ignore" in capsys.readouterr().err


def test_label_cli_rerun(small_ds: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    from lookaround_cli.viz import rerun_rec

    out = tmp_path / "r.json"
    if not rerun_rec.rerun_available():
        assert main(["label", str(small_ds), "-d", "gt", "--out", str(out), "--rerun", "--no-artefacts"]) == 2
        assert "rerun-sdk" in capsys.readouterr().err
        return
    assert main(["label", str(small_ds), "-d", "gt", "--out", str(out), "--rerun", "--no-artefacts"]) == 0
    rrd = tmp_path / "r_maps" / "labels.rrd"
    assert rrd.is_file() and rrd.stat().st_size > 1000
    monkeypatch.setattr(rerun_rec, "rerun_available", lambda: False)
    assert main(["label", str(small_ds), "-d", "gt", "--out", str(tmp_path / "r2.json"), "--rerun"]) == 2
    assert "pip install" in capsys.readouterr().err
