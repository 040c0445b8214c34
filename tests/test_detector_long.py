"""The bundled longer-trained detector is the stronger one, as its model card says (data_samples/detector/README.md)."""

from __future__ import annotations

from pathlib import Path

from lookaround_cli.bench.table1 import evaluate_on
from lookaround_cli.cli.app import main

REPO = Path(__file__).resolve().parents[1]
DET = REPO / "data_samples" / "detector"


def test_the_long_detector_beats_the_short_one_on_a_scene_neither_saw(tmp_path: Path) -> None:
    # shifted-seed3: Table I's domain, not a training scene of either detector (measured: 24.9 -> 39.6)
    views = tmp_path / "views"
    assert main(["sim", "testset", str(REPO / "data_samples" / "scenes" / "shifted-seed3"), "--n", "30", "--seed", "7",
                 "--out", str(views)]) == 0
    short = evaluate_on(str(DET / "compact_source.pt"), [views], "short", tmp_path / "short", threads=1)
    long = evaluate_on(str(DET / "compact_source_long.pt"), [views], "long", tmp_path / "long", threads=1)
    assert short["num_gt"] == long["num_gt"] > 20
    assert long["map50"] > short["map50"] + 0.05
