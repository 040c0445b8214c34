"""benchmarks/table1_row_tests.py: its t-tests against hand-computed statistics."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

from scipy import stats

ROOT = Path(__file__).resolve().parents[1]


def _module():
    spec = importlib.util.spec_from_file_location("table1_row_tests", ROOT / "benchmarks" / "table1_row_tests.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_row_tests_match_hand_computed_statistics() -> None:
    la = [0.35, 0.33, 0.34]
    rg = [0.36, 0.35, 0.38, 0.37]  # seed 3 only in this row: not in the comparison
    doc = {"off_the_shelf": {"map50": 0.34},
           "cells": [{"row": "Look Around", "column": "reconciliation", "seed": s, "map50": m} for s, m in enumerate(la)]
           + [{"row": "random goals", "column": "reconciliation", "seed": s, "map50": m} for s, m in enumerate(rg)]
           + [{"row": "random goals", "column": "ground-truth", "seed": 0, "map50": 0.4}]}
    res = _module().row_tests(doc)
    x, y = [100 * v for v in la], [100 * v for v in rg[:3]]
    (pair,) = res["focus_against"]
    assert pair["other"] == "random goals" and pair["n"] == 3 and pair["ahead"] == 0
    assert math.isclose(pair["diff"], sum(a - b for a, b in zip(x, y)) / 3)
    # Welch by hand: t = (mx - my) / sqrt(vx/nx + vy/ny), Welch-Satterthwaite degrees of freedom
    mx, my = sum(x) / 3, sum(y) / 3
    vx, vy = (sum((a - mx) ** 2 for a in x) / 2), (sum((b - my) ** 2 for b in y) / 2)
    se2 = vx / 3 + vy / 3
    t = (mx - my) / math.sqrt(se2)
    df = se2 ** 2 / ((vx / 3) ** 2 / 2 + (vy / 3) ** 2 / 2)
    assert math.isclose(pair["welch_p"], 2 * stats.t.sf(abs(t), df), rel_tol=1e-9)
    # paired by seed: a one-sample t-test of the differences
    d = [a - b for a, b in zip(x, y)]
    md = sum(d) / 3
    sd = math.sqrt(sum((v - md) ** 2 for v in d) / 2)
    assert math.isclose(pair["paired_p"], 2 * stats.t.sf(abs(md / (sd / math.sqrt(3))), 2), rel_tol=1e-9)
    cells = {(c["row"], c["column"]): c for c in res["cells"]}
    assert math.isclose(cells[("Look Around", "reconciliation")]["gain"], 0.0, abs_tol=1e-9)
    assert cells[("random goals", "ground-truth")]["p"] is None and cells[("random goals", "ground-truth")]["std"] is None
    assert math.isclose(res["off_the_shelf"], 34.0)
