"""The issue-20 acceptance analysis (benchmarks/policy_acceptance.py) on evaluations with known answers."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.policy_acceptance import analyse, compare, holm, markdown

POLICIES = {"/w/run-view-change": 1.5, "/w/run-disagreement": 1.0, "untrained:0": 0.9, "frontier": 1.0,
            "random-goals": 1.0, "greedy-disagreement": 1.2}


def _evaluation(path: Path, factors: dict[str, float]) -> None:
    episodes, summary = [], {}
    for name, f in factors.items():
        rows = [{"policy": name, "scene": f"viewdep-target:{300 + s}", "episode": e,
                 "disagreement": f * (100.0 + 10 * s + e), "instances": 4.0 if name != "frontier" else 2.0}
                for s in range(5) for e in range(2)]
        episodes += rows
        summary[name] = {"episodes": 10.0, "disagreement": sum(r["disagreement"] for r in rows) / 10, "disagreement_std": 0.0,
                         "instances": rows[0]["instances"], "explored_m2": 10.0}
    path.mkdir(parents=True)
    (path / "evaluation.json").write_text(json.dumps({"meta": {}, "summary": summary, "episodes": episodes}))


def test_holm_matches_the_hand_computation() -> None:
    # sorted 0.01, 0.03, 0.04 -> 3 x 0.01 = 0.03, 2 x 0.03 = 0.06, max(0.06, 1 x 0.04) = 0.06
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5]) == [0.5]


def test_compare_pairs_episodes_and_gives_the_exact_wilcoxon_p() -> None:
    a = {("s", i): 2.0 * (i + 1) for i in range(10)}
    b = {("s", i): float(i + 1) for i in range(10)} | {("other", 0): 5.0}  # unpaired episodes are left out
    r = compare(a, b)
    assert (r["pairs"], r["wins"]) == (10, 10)
    assert r["mean_ratio"] == pytest.approx(2.0) and r["geo_ratio"] == pytest.approx(2.0)
    assert r["p"] == pytest.approx(2 / 2**10)  # all 10 differences positive: the exact two-sided p
    assert compare(a, a)["p"] == 1.0


def test_analyse_reads_the_three_evaluations_and_decides_each_criterion(tmp_path: Path) -> None:
    _evaluation(tmp_path / "eval-stochastic", POLICIES)
    _evaluation(tmp_path / "eval-mean-goal", {"/w/run-view-change": 1.1, "random-goals": 1.0})
    out = analyse(tmp_path)
    st = out["eval-stochastic"]["run-view-change"]["disagreement"]
    assert st["frontier"]["mean_ratio"] == pytest.approx(1.5) and st["greedy-disagreement"]["mean_ratio"] == pytest.approx(1.25)
    assert all(r["p_holm"] == pytest.approx(3 * 2 / 2**10) for r in st.values())  # three equal p's, Holm x3
    v = out["verdict"]
    assert v["ahead of each baseline by >= 1.2x (Holm p < 0.05)"] is True
    assert v["untrained behind the trained policy (p < 0.05)"] is True
    assert v["mean goal ahead of random goals (p < 0.05)"] is True
    # per instance: frontier saw half the instances, so per instance the trained policy is behind it
    assert v["ahead in disagreement per instance (Holm p < 0.05)"] is False
    assert out["eval-stochastic"]["view-change vs disagreement reward"]["mean_ratio"] == pytest.approx(1.5)
    assert "eval-detector" not in out
    md = markdown(out)
    assert "| run-view-change vs frontier (per episode) | 10 |" in md and "not run" not in md
