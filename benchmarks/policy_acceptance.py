"""Issue 20's acceptance tests on the held-out evaluation of ``benchmarks/lookaround_policy/PROTOCOL.md``.

Reads the three ``explore eval`` folders that ``benchmarks/lookaround_policy/commands.sh`` writes
(``eval-stochastic``, ``eval-mean-goal``, ``eval-detector`` under ``--work``), pairs the episodes by
(scene, episode) -- every policy started from the same pose with the same noise seeds -- and tests:

- the trained policy (``run-view-change``) against frontier, random goals and greedy-disagreement:
  mean and geometric-mean ratio of the disagreement per episode, two-sided Wilcoxon signed-rank test on
  the paired differences, Holm-corrected over the three baselines; the same for the disagreement per
  instance of the final map ("per object seen");
- the reward ablation (``run-disagreement``, the paper's reward) the same way, and against the
  view-change run;
- ``untrained`` against the trained policy; the mean goal (``--no-stochastic``) against random goals.

Run (from the repository root, after ``STAGE=eval bash benchmarks/lookaround_policy/commands.sh``)::

    .venv/bin/python -m benchmarks.policy_acceptance [--work benchmarks/_work/lookaround_policy]

Writes ``benchmarks/results/lookaround_policy/acceptance.{json,md}`` and copies each run's
``reward_curve.png``/``.json``, ``config.json`` and ``summary.json`` there.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import wilcoxon

from benchmarks.common import RESULTS, WORK

BASELINES = ("frontier", "random-goals", "greedy-disagreement")
TRAINED, ABLATION = "run-view-change", "run-disagreement"


def _policy_key(name: str) -> str:
    """A policy's short name: the run folder's name for trained runs, else the name as given."""
    for run in (TRAINED, ABLATION):
        if run in name:
            return run
    return name.split(":")[0]


def paired(doc: dict[str, Any], metric: str) -> dict[str, dict[tuple[str, int], float]]:
    """``{policy: {(scene, episode): value}}`` of one metric (``per_instance``: disagreement / instances)."""
    out: dict[str, dict[tuple[str, int], float]] = {}
    for e in doc["episodes"]:
        if metric == "per_instance":
            v = float(e["disagreement"]) / max(float(e.get("instances", 0.0)), 1.0)
        else:
            v = float(e[metric])
        out.setdefault(_policy_key(e["policy"]), {})[(e["scene"], int(e["episode"]))] = v
    return out


def holm(pvalues: list[float]) -> list[float]:
    """Holm's step-down correction of ``pvalues`` (same order)."""
    order = np.argsort(pvalues)
    m = len(pvalues)
    adj = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))
        adj[i] = running
    return adj.tolist()


def compare(a: dict[tuple[str, int], float], b: dict[tuple[str, int], float]) -> dict[str, Any]:
    """Policy ``a`` against ``b`` on their common episodes: ratios, mean difference and the Wilcoxon p."""
    keys = sorted(set(a) & set(b))
    x = np.array([a[k] for k in keys])
    y = np.array([b[k] for k in keys])
    d = x - y
    ratio = x / np.maximum(y, 1e-9)
    p = 1.0 if not np.any(d) else float(wilcoxon(x, y, zero_method="wilcox", alternative="two-sided").pvalue)
    return {"pairs": len(keys), "mean_a": float(x.mean()), "mean_b": float(y.mean()), "mean_ratio": float(ratio.mean()),
            "geo_ratio": float(np.exp(np.mean(np.log(np.maximum(ratio, 1e-9))))), "mean_diff": float(d.mean()),
            "wins": int((d > 0).sum()), "p": p}


def family(doc: dict[str, Any], policy: str, metric: str) -> dict[str, Any]:
    """``policy`` against the three baselines on ``metric``, Holm-corrected."""
    vals = paired(doc, metric)
    rows = {b: compare(vals[policy], vals[b]) for b in BASELINES if b in vals and policy in vals}
    for b, p in zip(rows, holm([r["p"] for r in rows.values()])):
        rows[b]["p_holm"] = p
    return rows


def analyse(work: Path) -> dict[str, Any]:
    """Every test of the protocol on the evaluations under ``work``."""
    out: dict[str, Any] = {"work": str(work)}
    for ev in ("eval-stochastic", "eval-detector"):
        f = work / ev / "evaluation.json"
        if not f.is_file():
            continue
        doc = json.loads(f.read_text())
        vals = paired(doc, "disagreement")
        res: dict[str, Any] = {"summary": {_policy_key(k): v for k, v in doc["summary"].items()}}
        for pol in (TRAINED, ABLATION):
            if pol in vals:
                res[pol] = {"disagreement": family(doc, pol, "disagreement"), "per_instance": family(doc, pol, "per_instance")}
        if TRAINED in vals and ABLATION in vals:
            res["view-change vs disagreement reward"] = compare(vals[TRAINED], vals[ABLATION])
        if TRAINED in vals and "untrained" in vals:
            res["trained vs untrained"] = compare(vals[TRAINED], vals["untrained"])
        out[ev] = res
    f = work / "eval-mean-goal" / "evaluation.json"
    if f.is_file():
        vals = paired(json.loads(f.read_text()), "disagreement")
        if TRAINED in vals and "random-goals" in vals:
            out["mean goal vs random goals"] = compare(vals[TRAINED], vals["random-goals"])
    out["verdict"] = verdict(out)
    return out


def verdict(out: dict[str, Any]) -> dict[str, bool | None]:
    """The protocol's yes/no per criterion (on the stand-in evaluation; None where it did not run)."""
    st = out.get("eval-stochastic", {}).get(TRAINED)
    v: dict[str, bool | None] = {"ahead of each baseline by >= 1.2x (Holm p < 0.05)": None,
                                 "ahead in disagreement per instance (Holm p < 0.05)": None,
                                 "mean goal ahead of random goals (p < 0.05)": None,
                                 "untrained behind the trained policy (p < 0.05)": None}
    if st:
        v["ahead of each baseline by >= 1.2x (Holm p < 0.05)"] = all(
            r["mean_ratio"] >= 1.2 and r["p_holm"] < 0.05 and r["mean_diff"] > 0 for r in st["disagreement"].values())
        v["ahead in disagreement per instance (Holm p < 0.05)"] = all(
            r["p_holm"] < 0.05 and r["mean_diff"] > 0 for r in st["per_instance"].values())
    mg = out.get("mean goal vs random goals")
    if mg:
        v["mean goal ahead of random goals (p < 0.05)"] = mg["p"] < 0.05 and mg["mean_diff"] > 0
    tu = out.get("eval-stochastic", {}).get("trained vs untrained")
    if tu:
        v["untrained behind the trained policy (p < 0.05)"] = tu["p"] < 0.05 and tu["mean_diff"] > 0
    return v


def _row(name: str, r: dict[str, Any]) -> str:
    ph = f"{r['p_holm']:.3f}" if "p_holm" in r else "-"
    return (f"| {name} | {r['pairs']} | {r['mean_a']:.1f} | {r['mean_b']:.1f} | {r['mean_ratio']:.2f} | {r['geo_ratio']:.2f} | "
            f"{r['wins']}/{r['pairs']} | {r['p']:.3f} | {ph} |")


def markdown(out: dict[str, Any]) -> str:
    """The acceptance report."""
    head = ["| comparison (A vs B) | pairs | mean A | mean B | mean ratio | geometric ratio | A ahead | Wilcoxon p | Holm p |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    L = ["# Issue 20 acceptance: the Look Around policy on held-out scenes", "",
         "Protocol: [`benchmarks/lookaround_policy/PROTOCOL.md`](../../lookaround_policy/PROTOCOL.md); command: "
         "`python -m benchmarks.policy_acceptance` after `benchmarks/lookaround_policy/commands.sh`.", ""]
    for ev, title in (("eval-stochastic", "With the fitted stand-in (the detector trained on), stochastic goals"),
                      ("eval-detector", "With the detector itself (`compact_viewdep_longtail.pt`), stochastic goals")):
        res = out.get(ev)
        if not res:
            continue
        L += [f"## {title}", "", "| policy | episodes | disagreement | instances | explored m^2 |", "|---|---:|---:|---:|---:|"]
        for name, s in res["summary"].items():
            L.append(f"| {name} | {int(s['episodes'])} | {s['disagreement']:.0f} ± {s['disagreement_std']:.0f} | "
                     f"{s['instances']:.1f} | {s['explored_m2']:.1f} |")
        L += [""] + head
        for pol in (TRAINED, ABLATION):
            for metric in ("disagreement", "per_instance"):
                for b, r in res.get(pol, {}).get(metric, {}).items():
                    L.append(_row(f"{pol} vs {b} ({'per instance' if metric == 'per_instance' else 'per episode'})", r))
        for k in ("view-change vs disagreement reward", "trained vs untrained"):
            if k in res:
                L.append(_row(k, res[k]))
        L.append("")
    if "mean goal vs random goals" in out:
        L += ["## The mean goal alone (`--no-stochastic`), fitted stand-in", ""] + head
        L += [_row("mean goal vs random goals", out["mean goal vs random goals"]), ""]
    L += ["## Verdict (the protocol's criteria, on the stand-in evaluation)", ""]
    for k, v in out["verdict"].items():
        L.append(f"- {k}: {'yes' if v else 'no' if v is not None else 'not run'}")
    return "\n".join(L) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--work", type=Path, default=WORK / "lookaround_policy")
    ap.add_argument("--out", type=Path, default=RESULTS / "lookaround_policy")
    args = ap.parse_args()
    out = analyse(args.work)
    args.out.mkdir(parents=True, exist_ok=True)
    for run in (TRAINED, ABLATION):
        for name in ("reward_curve.png", "reward_curve.json", "config.json", "summary.json"):
            src = args.work / run / name
            if src.is_file():
                (args.out / run).mkdir(exist_ok=True)
                shutil.copy2(src, args.out / run / name)
    (args.out / "acceptance.json").write_text(json.dumps(out, indent=2) + "\n")
    (args.out / "acceptance.md").write_text(markdown(out))
    print(markdown(out))


if __name__ == "__main__":
    main()
