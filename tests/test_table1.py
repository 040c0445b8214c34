"""`lookaround bench table1`: config loading, pooling of test sets, and the whole pipeline on the smallest setting."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from lookaround_cli.bench.config import QUICK, RowSpec, Table1Config, load_table1_config
from lookaround_cli.bench.table1 import resolve_key_rows, run_table1
from lookaround_cli.bench.table1_report import cell_stats
from lookaround_cli.errors import InputError
from lookaround_cli.evaluation.checkpoint_eval import pool_coco
from lookaround_cli.evaluation.coco_eval import evaluate_boxes

ROOT = Path(__file__).resolve().parents[1]


def _coco(cat_ids: dict[str, int], seed: int) -> tuple[dict, list[dict]]:
    rng = np.random.default_rng(seed)
    images = [{"id": 10 + i, "file_name": f"rgb/{i:06d}.jpg", "width": 100, "height": 100} for i in range(4)]
    anns, res = [], []
    for im in images:
        for cid in cat_ids.values():
            x, y = rng.uniform(0, 60, 2)
            anns.append({"id": len(anns) + 1, "image_id": im["id"], "category_id": cid, "bbox": [x, y, 30, 30], "area": 900, "iscrowd": 0})
            res.append({"image_id": im["id"], "category_id": cid, "bbox": [x + rng.uniform(-8, 8), y, 30, 30], "score": float(rng.uniform())})
    return {"images": images, "annotations": anns, "categories": [{"id": v, "name": k} for k, v in cat_ids.items()]}, res


def test_pool_coco_matches_categories_by_name_and_keeps_the_metric() -> None:
    a = _coco({"bed": 1, "tv": 2}, 0)
    b = _coco({"tv": 7, "bed": 9}, 1)  # another dataset with other category ids
    gt, res = pool_coco([a, b])
    assert len(gt["images"]) == 8 and len({im["id"] for im in gt["images"]}) == 8
    assert {c["name"]: c["id"] for c in gt["categories"]} == {"bed": 1, "tv": 2}
    # reference: the same two datasets written by hand into one file with consistent ids
    b_ref_gt, b_ref_res = _coco({"tv": 2, "bed": 1}, 1)
    ref_gt = {"images": a[0]["images"] + [{**im, "id": im["id"] + 100} for im in b_ref_gt["images"]],
              "annotations": a[0]["annotations"] + [{**x, "id": x["id"] + 100, "image_id": x["image_id"] + 100}
                                                    for x in b_ref_gt["annotations"]],
              "categories": a[0]["categories"]}
    ref_res = a[1] + [{**r, "image_id": r["image_id"] + 100} for r in b_ref_res]
    pooled, ref = evaluate_boxes(gt, res), evaluate_boxes(ref_gt, ref_res)
    assert pooled.num_gt == ref.num_gt == 16
    assert pooled.map50 == pytest.approx(ref.map50, abs=1e-12)
    assert pooled.map == pytest.approx(ref.map, abs=1e-12)
    assert 0 < ref.map < 1


def test_cell_stats_mean_and_sample_std() -> None:
    rs = [{"row": "r", "column": "c", "seed": s, "map50": v} for s, v in ((0, 0.10), (1, 0.14), (2, 0.12))]
    st = cell_stats(rs, "r", "c")
    assert st["n"] == 3 and st["mean"] == pytest.approx(12.0) and st["std"] == pytest.approx(2.0)
    assert cell_stats(rs, "r", "other") is None


def test_best_baseline_is_the_best_baseline_row() -> None:
    cfg = Table1Config(rows=(RowSpec("a", "random-goals", baseline=True), RowSpec("b", "frontier", baseline=True),
                             RowSpec("L", "lookaround")), key_rows=("L", "best-baseline"))
    res = [{"row": "a", "column": "reconciliation", "seed": 0, "map50": 0.2},
           {"row": "b", "column": "reconciliation", "seed": 0, "map50": 0.3},
           {"row": "L", "column": "reconciliation", "seed": 0, "map50": 0.9}]
    assert resolve_key_rows(cfg, res) == ["L", "b"]


def test_config_file_yaml_and_errors(tmp_path: Path) -> None:
    p = tmp_path / "t.yaml"
    p.write_text("steps_per_scene: 7\nrows:\n  - {name: RG, policy: random-goals, baseline: true}\n  - frontier\n"
                 "key_rows: [best-baseline]\nfinetune: {epochs: 1}\n")
    cfg = load_table1_config(p)
    assert cfg.steps_per_scene == 7 and [r.name for r in cfg.rows] == ["RG", "frontier"] and cfg.rows[1].baseline
    assert cfg.finetune["epochs"] == 1 and cfg.finetune["optimizer"] == Table1Config().finetune["optimizer"]
    # the Table I label settings, unless a file's label table replaces them (an empty one: the label defaults)
    assert cfg.label == {"merge_codetected": True, "min_view_support": 0.2}
    p.write_text("label: {}\n")
    assert load_table1_config(p).label == {}
    p.write_text("label: {min_view_support: 0.5}\n")
    assert load_table1_config(p).label == {"min_view_support": 0.5}
    p.write_text("colums: [seal]\n")
    with pytest.raises(InputError, match="unknown option"):
        load_table1_config(p)
    p.write_text("explore_scenes: [target:100]\ntest_scenes: [target:100]\n")
    with pytest.raises(InputError, match="unseen"):
        load_table1_config(p)
    p.write_text("columns: [seal, magic]\n")
    with pytest.raises(InputError, match="magic"):
        load_table1_config(p)
    # a nested map table reaches the voxel map config of every label column
    p.write_text("label: {min_view_support: 0.5, map: {class_rule: mean}}\n")
    from lookaround_cli.bench.table1 import Table1Run

    lab = Table1Run(load_table1_config(p), tmp_path / "run").label_config("reconciliation")
    assert lab.map.class_rule == "mean" and lab.map.voxel_size == 0.05 and lab.min_view_support == 0.5
    p.write_text("label_detections: oracle\n")
    with pytest.raises(InputError, match="label_detections"):
        load_table1_config(p)


def test_label_detections_pick_the_label_source(tmp_path: Path) -> None:
    from lookaround_cli.bench.table1 import Table1Run
    from lookaround_cli.labeling.synthetic import write_box_dataset

    cfg = dataclasses.replace(Table1Config(), explore_scenes=("shifted:300",), label_detections="gt-noisy",
                              label={"artefacts": False})
    run = Table1Run(cfg, tmp_path / "t1", log=lambda m: None)
    d = run.data_dir("Look Around", 3, "shifted:300")
    write_box_dataset(d, episodes=1, frames=8, seed=0)
    stats = run.label("Look Around", 3, ("reconciliation", "ground-truth"))
    doc = json.loads((d / "labels" / "reconciliation.json").read_text())
    # the row's seed seeds the noise; the summary carries the labels' quality against the true masks
    assert doc["info"]["detections"]["name"] == "gt-noisy:3" and doc["info"]["detections"]["seed"] == 3
    assert stats["reconciliation"]["shifted:300"]["quality"]["labels"]["overall"]["tp"] > 0
    assert not (d / "labels" / "ground-truth.json").exists()
    # the detector's labels need its cached detections, which this dataset lacks
    run2 = Table1Run(dataclasses.replace(cfg, label_detections="detector"), tmp_path / "t2", log=lambda m: None)
    write_box_dataset(run2.data_dir("Look Around", 3, "shifted:300"), episodes=1, frames=8, seed=0)
    with pytest.raises(InputError, match="offtheshelf"):
        run2.label("Look Around", 3, ("reconciliation",))


def test_quick_path_produces_a_finite_table_and_resumes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # a relative --out, away from the checkout (bundled paths still resolve)
    cfg = dataclasses.replace(
        load_table1_config(None, QUICK), test_views=4, steps_per_scene=8, rows=(RowSpec("Look Around", "lookaround", stochastic=True),
                                                     RowSpec("random goals", "random-goals", baseline=True)),
        seeds=(0, 1), key_rows=("Look Around",), key_columns=("reconciliation",),
        finetune={**QUICK.finetune, "epochs": 1, "max_steps": 1, "batch_size": 4}, jobs=1)
    doc = run_table1(cfg, "t1", log=lambda m: None)
    out = tmp_path / "t1"
    for row in ("Look Around", "random goals"):
        for col in cfg.columns:
            st = doc["table"][row][col]
            assert st is not None and math.isfinite(st["mean"]), (row, col)
    assert doc["table"]["Look Around"]["reconciliation"]["n"] == 2
    assert doc["table"]["random goals"]["reconciliation"]["n"] == 1
    assert math.isfinite(doc["off_the_shelf"]["map50"])
    assert doc["frames_per_row"] == 9
    md = (out / "table1.md").read_text()
    assert "| Look Around |" in md and "Off-the-shelf detector" in md
    saved = json.loads((out / "table1.json").read_text())
    assert saved["config"]["steps_per_scene"] == 8 and saved["version"]
    for p in saved["pictures"]:
        assert (out / p).is_file() and (out / p).stat().st_size > 1000, p
    for r in saved["cells"]:
        assert (out / r["report"]).is_file(), r["report"]
    assert (out / "rows/look-around/seed0/data/shifted-seed3/labels/reconciliation.summary.json").is_file()
    # the ground truth of the explored frames came through ingest, and the labels were scored against it
    lab = saved["labels"]["Look Around"]["reconciliation"]
    assert lab["labels"] > 0 and 0 <= lab["precision"] <= 1
    # the per-class counts add up to the pooled ones, and the markdown shows both per-class tables
    pc = lab["per_class"]
    assert sum(c["labels"] for c in pc.values()) == lab["labels"]
    assert sum(c["tp"] for c in pc.values()) == round(lab["precision"] * lab["labels"])
    assert sum(c["gt"] for c in pc.values()) == round(lab["precision"] * lab["labels"] / lab["recall"])
    assert "## Per class" in md and "| Look Around / reconciliation |" in md
    off_row = next(line for line in md.splitlines() if line.startswith("| off-the-shelf |"))
    assert off_row.count("|") == len(saved["off_the_shelf"]["per_class"]) + 2
    tv = saved["off_the_shelf"]["per_class"]["tv"]
    assert f"{100 * tv:.1f}" in off_row
    # resume: nothing is recomputed (also with another number of parallel jobs, which only changes the pace)
    cell = out / "cells" / "look-around" / "reconciliation" / "seed1" / "result.json"
    mtime = cell.stat().st_mtime_ns
    (out / "timings.json").write_text(json.dumps({"note": "reuses another run's frames"}))  # as written by hand
    doc2 = run_table1(dataclasses.replace(cfg, jobs=2), "t1", log=lambda m: None)
    timings = json.loads((out / "timings.json").read_text())
    assert timings["invocations"] == 1 and timings["wall_s"] >= 0 and timings["note"] == "reuses another run's frames"
    assert cell.stat().st_mtime_ns == mtime
    assert doc2["table"] == doc["table"]
    # appending a seed resumes the run and adds only that seed's cells
    doc3 = run_table1(dataclasses.replace(cfg, seeds=(0, 1, 2)), "t1", log=lambda m: None)
    assert cell.stat().st_mtime_ns == mtime
    assert doc3["table"]["Look Around"]["reconciliation"]["n"] == 3
    assert doc3["table"]["Look Around"]["self-training"] == doc["table"]["Look Around"]["self-training"]
    assert json.loads((out / "config.json").read_text())["config"]["seeds"] == [0, 1, 2]
    # so does appending a key column: its cells for the extra seeds, from the explored data
    cfg = dataclasses.replace(cfg, seeds=(0, 1, 2), key_columns=("reconciliation", "self-training"))
    doc4 = run_table1(cfg, "t1", log=lambda m: None)
    assert cell.stat().st_mtime_ns == mtime
    assert doc4["table"]["Look Around"]["self-training"]["n"] == 3
    assert doc4["table"]["Look Around"]["reconciliation"] == doc3["table"]["Look Around"]["reconciliation"]
    # and so does adding a perception column anywhere in the list (its cells, from the explored frames)
    assert cfg.columns == ("self-training", "reconciliation")
    cfg = dataclasses.replace(cfg, columns=("self-training", "seal", "reconciliation"))
    doc5 = run_table1(cfg, "t1", log=lambda m: None)
    assert cell.stat().st_mtime_ns == mtime
    assert doc5["table"]["Look Around"]["seal"]["n"] == 1 and math.isfinite(doc5["table"]["random goals"]["seal"]["mean"])
    assert doc5["table"]["Look Around"]["self-training"] == doc4["table"]["Look Around"]["self-training"]
    assert "| exploration policy | self training | seal | reconciliation |" in (out / "table1.md").read_text()
    for bad in ({"seeds": (0, 1)}, {"key_columns": ("self-training", "reconciliation")},  # dropping or reordering
                {"columns": ("self-training", "reconciliation")}, {"columns": ("seal", "self-training", "reconciliation")}):
        with pytest.raises(InputError, match="another config"):
            run_table1(dataclasses.replace(cfg, **bad), out, log=lambda m: None)
    # another config in the same folder needs --overwrite
    with pytest.raises(InputError, match="another config"):
        run_table1(dataclasses.replace(cfg, test_views=5), out, log=lambda m: None)
    # so does a change of the resolved label config (config.json records it, defaults included)
    rec = json.loads((out / "config.json").read_text())["label"]["reconciliation"]
    assert rec["min_view_support"] == 0.2 and rec["merge_codetected"] is True and rec["floor_clearance"] == 0.1
    # a config recorded before label_detections and min_label_score existed resumes (their values
    # "detector" and None compute what the code did then)
    cfg_path = out / "config.json"
    recorded = json.loads(cfg_path.read_text())
    del recorded["config"]["label_detections"]
    for v in recorded["label"].values():
        del v["min_label_score"]
    cfg_path.write_text(json.dumps(recorded))
    run_table1(cfg, out, log=lambda m: None)
    assert cell.stat().st_mtime_ns == mtime
    # but a run that sets it is another config
    with pytest.raises(InputError, match="another config"):
        run_table1(dataclasses.replace(cfg, label={**cfg.label, "min_label_score": 0.7}), out, log=lambda m: None)
    from lookaround_cli.bench.table1 import Table1Run
    from lookaround_cli.labeling.config import LabelConfig

    # (as after an upgrade that changed a default)
    monkeypatch.setattr(Table1Run, "label_config", lambda self, m: LabelConfig(method=m, min_view_support=0.5))
    with pytest.raises(InputError, match="another config"):
        run_table1(cfg, out, log=lambda m: None)


def test_flags_override_the_file_and_paths_resolve_from_anywhere(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "t.toml"
    p.write_text('[table1]\nexplore_scenes = ["data_samples/scenes/shifted-seed3"]\ntest_scenes = ["shifted:100"]\n'
                 '[table1.finetune]\nlr = 0.003\n')
    monkeypatch.chdir(tmp_path)  # not the checkout: bundled paths are found in the checkout
    cfg = load_table1_config(p, overrides={"finetune": {"epochs": 4}, "steps_per_scene": 9})
    assert cfg.finetune["lr"] == 0.003 and cfg.finetune["epochs"] == 4 and cfg.steps_per_scene == 9
    assert Path(cfg.detector).is_file() and Path(cfg.explore_scenes[0], "scene.json").is_file()
    assert cfg.test_scenes == ("shifted:100",)
