"""`explore replay` over a real recording (issue 20): the Open3D living room with the shipped imported
detections; the disagreement trace, the goals greedy-disagreement and the bundled policy would pick,
and the online map's score threshold (the labeller's 0.5) against every detection."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from lookaround_cli.cli.app import main

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]
PRED = REPO / "data_samples" / "detections" / "livingroom_compact_source.json"


@pytest.fixture(scope="module")
def livingroom(shared_data: Path, tmp_path_factory) -> Path:
    src = shared_data / "open3d_livingroom"
    if not src.is_dir():
        pytest.skip(f"{src} not found (the third-party recordings in ../shared/data)")
    ds = tmp_path_factory.mktemp("replay") / "livingroom"
    assert main(["ingest", str(src), "--out", str(ds), "--stride", "7"]) == 0
    assert main(["detect", str(ds), "--import", str(PRED), "--detector", "compact-source",
                 "--classes", "couch,potted plant,bed,toilet,tv,dining table"]) == 0
    return ds


def _trace(out: Path) -> list[dict]:
    with open(out / "trace.csv") as f:
        return list(csv.DictReader(f))


def test_replay_greedy_and_bundled_policy_on_the_living_room(livingroom: Path, tmp_path: Path) -> None:
    outs = {}
    for pol in ("greedy-disagreement", "lookaround"):
        out = tmp_path / pol
        assert main(["explore", "replay", str(livingroom), "--policy", pol, "--out", str(out), "--goal-interval", "5"]) == 0
        outs[pol] = out
        for name in ("trace.csv", "goals.json", "summary.json", "open3d_livingroom_topdown.png", "open3d_livingroom_trace.png"):
            assert (out / name).is_file(), name
    tr = _trace(outs["greedy-disagreement"])
    assert len(tr) == 31 and [int(r["frame"]) for r in tr] == list(range(31))
    summ = json.loads((outs["greedy-disagreement"] / "summary.json").read_text())["episodes"]["open3d_livingroom"]
    assert float(tr[-1]["disagreement"]) == pytest.approx(summ["disagreement"], rel=1e-4) and summ["disagreement"] > 0
    # the recording's path is replayed, not the policy's: the same trace whatever the policy
    assert [r["disagreement"] for r in _trace(outs["lookaround"])] == [r["disagreement"] for r in tr]
    goals = json.loads((outs["greedy-disagreement"] / "goals.json").read_text())
    assert [g["frame"] for g in goals] == [0, 5, 10, 15, 20, 25, 30]
    assert goals[0]["reason"]["mode"] == "frontier"  # nothing detected in the first frame's map yet
    views = [g for g in goals if g["reason"]["mode"] == "instance"]
    assert views
    for g in views:  # a goal at a viewing distance of its target, in the bearing sector it names, not one seen before
        rel = np.subtract(g["goal"], g["reason"]["instance_xy"])
        assert 1.2 <= np.linalg.norm(rel) <= 2.8
        sector = int(np.floor((math.atan2(rel[1], rel[0]) + math.pi / 8) / (math.pi / 4))) % 8
        assert sector == g["reason"]["sector"] and sector not in g["reason"]["seen_sectors"]
    assert all(g["goal"] is not None and np.all(np.isfinite(g["goal"])) for g in json.loads((outs["lookaround"] / "goals.json").read_text()))


def test_replay_map_threshold_keeps_only_confident_detections(livingroom: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "all.toml"
    cfg.write_text("[explore]\nmap_score_threshold = 0.0\n")
    res = {}
    for name, extra in (("aligned", []), ("all", ["--config", str(cfg)])):
        out = tmp_path / name
        assert main(["explore", "replay", str(livingroom), "--policy", "frontier", "--out", str(out), *extra]) == 0
        res[name] = json.loads((out / "summary.json").read_text())["episodes"]["open3d_livingroom"]
    scores = np.array([d["score"] for d in json.loads(PRED.read_text())])
    assert 0 < (scores >= 0.5).sum() < 0.1 * len(scores)  # the file: mostly weak detections
    assert 0 < res["aligned"]["instances"] < res["all"]["instances"]
    assert res["aligned"]["disagreement"] < 0.5 * res["all"]["disagreement"]
