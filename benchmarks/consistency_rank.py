"""Does the label-free consistency score rank detectors like their true mAP@50? (issue 26, item 3)

Protocol (written before the run; also the top of ``consistency_rank.md``):

- **Question.** A user without ground truth fine-tunes a detector on their recording and runs
  ``lookaround eval --consistency`` before and after. Does a higher score mean a better detector?
  We measure how well the score orders detectors whose true mAP@50 is known.
- **Detectors.** The two off-the-shelf checkpoints in ``data_samples/detector/`` and the fine-tuned
  cells of Table I runs (``lookaround bench table1 --quick --config
  benchmarks/consistency_rank_cells.yaml``: the Look Around row; self-training, SEAL,
  reconciliation and ground-truth columns; seeds 0-3; 16 cells). True mAP@50: each cell's score on
  the Table I test set (``shifted:100``, ``shifted:101``, 50 random views each), from the runs'
  ``result.json``; the off-the-shelf detectors scored on the same test set.
- **Held-out frames** (no detector was trained or tested on them): frontier-policy recordings of two
  unseen scenes of the same family, ``shifted:400`` and ``shifted:401``, 150 steps each (302 frames),
  written by ``lookaround sim record --format dataset``. Every detector is run on them and scored
  label-free; their ground truth is used only for a second reference, the detector's mAP@50 on these
  same frames.
- **Scores.** Primary: ``consistency`` (mean over map instances of the share of views with a matched
  detection of the instance's consensus class) on the detector's *own* map, the default of
  ``eval --consistency``. Secondary: the same on *shared* instances (the map of the off-the-shelf
  ``compact_source`` detections, ``eval --consistency --labels``), the median agreement and the mean
  detection rate. Settings: the defaults of :class:`~lookaround_cli.labeling.map_consistency.ConsistencyConfig`
  (chosen on the bundled sample log with ground-truth detections, not on these detectors).
- **Statistics.** Spearman's rho between score and mAP@50 over the detectors (scipy), with a 95 %
  bootstrap interval (detectors resampled, 2000 draws) and the p-value; the share of detector pairs
  the score orders like mAP@50; for "did fine-tuning help?": the share of cells where the sign of the
  score change from the off-the-shelf ``compact_source`` agrees with the sign of the mAP@50 change.
- **What counts as useful.** rho >= 0.5 with the bootstrap interval above 0: the score ranks
  detectors usefully. rho in (-0.3, 0.3) or an interval that includes 0: no evidence it ranks them
  (report as such). rho <= -0.3: misleading. The mAP@50 spread among the cells is small (a few
  points), so a weak result can be a property of the detector set; the report says so with the
  spread.

Run (from the repository root). The two table folders took 10 and 44 minutes, the scoring about
35 minutes for 18 detectors, on 2 cores shared with other jobs (load about 9); the scoring is
resumable (every detector's row is kept under ``--work/rows``)::

    .venv/bin/lookaround bench table1 --quick --config benchmarks/consistency_rank_cells.yaml --out /tmp/crank/table1
    .venv/bin/python -m benchmarks.consistency_rank --runs /tmp/crank/table1 --work /tmp/crank/work
    .venv/bin/python -m benchmarks.consistency_rank --report-only      # rewrite the .md/.png from the .json

Writes ``benchmarks/results/consistency_rank.json``, ``.md`` and ``.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from lookaround_cli import __version__
from lookaround_cli.io.atomic import write_bytes_atomic, write_json_atomic

_HEAD = "Protocol (written before the run; also the top of ``consistency_rank.md``):"
PROTOCOL = __doc__.split(_HEAD, 1)[1].split("Run (from", 1)[0].strip()
OFF_THE_SHELF = ("data_samples/detector/compact_source.pt", "data_samples/detector/compact_source_long.pt")
HELD_OUT = ("shifted:400", "shifted:401")
STEPS = 150
SCORES = ("consistency", "consistency_shared", "agreement_median", "detection_rate_mean")


def held_out_datasets(work: Path, steps: int, log: Any) -> list[Path]:
    """Record (or reuse) the held-out frontier recordings as datasets."""
    from lookaround_cli.policy.scenes import parse_scenes
    from lookaround_cli.policy.record import record
    from lookaround_cli.sim.recorder import RecordConfig
    from lookaround_cli.sim.simulator import SimConfig

    out = []
    for k, spec in enumerate(HELD_OUT):
        d = work / "heldout" / spec.replace(":", "-")
        if not (d / "dataset.json").is_file():
            log(f"record {spec} ({steps} steps)")
            scene = parse_scenes([spec])[0].load(work / "scenes")
            record(scene, d, SimConfig(seed=500 + k), RecordConfig(steps=steps, policy="frontier", fmt="dataset", overwrite=True))
        out.append(d)
    return out


def detectors(runs: list[Path]) -> list[dict[str, Any]]:
    """The detectors: name, weights, Table I test mAP@50 (None for the off-the-shelf ones, filled later)."""
    out = [{"name": Path(p).stem, "weights": p, "kind": "off-the-shelf", "test_map50": None} for p in OFF_THE_SHELF]
    for run in runs:
        for res in sorted(run.glob("cells/*/*/seed*/result.json")):
            r = json.loads(res.read_text())
            model = res.parent / "finetune" / "model.pt"
            if model.is_file():
                out.append({"name": f"{r['column']}-s{r['seed']}", "weights": str(model), "kind": f"cell {r['row']} / {r['column']}",
                            "seed": r["seed"], "test_map50": r["map50"], "run": str(run)})
    return out


def pooled(results: list[Any]) -> dict[str, Any]:
    """Instance statistics pooled over several datasets' consistency results."""
    from lookaround_cli.labeling.map_consistency import summarise_instances
    from lookaround_cli.evaluation.view_agreement import ObjectStats

    parts = [r.instances for r in results]
    fields = ObjectStats.__dataclass_fields__
    merged = ObjectStats(*(np.concatenate([getattr(p, f) for p in parts]) for f in fields))
    return summarise_instances(merged)


def spearman_with_ci(x: np.ndarray, y: np.ndarray, draws: int = 2000, seed: int = 0) -> dict[str, Any]:
    """Spearman's rho (scipy), its p-value and a percentile bootstrap interval over the pairs."""
    from scipy.stats import spearmanr

    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 3:
        return {"rho": None, "p": None, "ci95": None, "n": int(len(x))}
    rho, p = spearmanr(x, y)
    rng = np.random.default_rng(seed)
    boots = []
    for _ in range(draws):
        i = rng.integers(0, len(x), len(x))
        if np.ptp(x[i]) == 0 or np.ptp(y[i]) == 0:
            continue
        boots.append(spearmanr(x[i], y[i])[0])
    ci = [float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))] if boots else None
    pairs = same = 0
    for a in range(len(x)):
        for b in range(a + 1, len(x)):
            if x[a] == x[b] or y[a] == y[b]:
                continue
            pairs += 1
            same += int((x[a] - x[b]) * (y[a] - y[b]) > 0)
    return {"rho": float(rho), "p": float(p), "ci95": ci, "n": int(len(x)), "pairs_concordant": (same / pairs) if pairs else None}


def verdict(st: dict[str, Any]) -> str:
    """The protocol's reading of one correlation."""
    rho, ci = st.get("rho"), st.get("ci95")
    if rho is None:
        return "too few detectors"
    if rho >= 0.5 and ci is not None and ci[0] > 0:
        return "ranks usefully"
    if rho <= -0.3:
        return "misleading"
    if ci is None or ci[0] <= 0 <= ci[1] or abs(rho) < 0.3:
        return "no evidence it ranks detectors"
    return "weak"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", nargs="+", type=Path, default=[], help="Table I run folders with the cells")
    ap.add_argument("--work", type=Path, default=Path("/tmp/consistency_rank"), help="held-out recordings and caches")
    ap.add_argument("--steps", type=int, default=STEPS)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/consistency_rank"))
    ap.add_argument("--report-only", action="store_true", help="rewrite the Markdown from the JSON of an earlier run")
    args = ap.parse_args(argv)
    if args.report_only:
        doc = json.loads(args.out.with_suffix(".json").read_text())
        write_bytes_atomic(args.out.with_suffix(".md"), markdown(doc).encode())
        write_bytes_atomic(args.out.with_suffix(".png"), scatter_png(doc))
        return 0
    import torch

    torch.set_num_threads(1)
    from lookaround_cli.bench.table1 import evaluate_on
    from lookaround_cli.detection.config import InferenceConfig
    from lookaround_cli.detection.inference import Detector
    from lookaround_cli.evaluation.checkpoint_eval import detector_results, load_ground_truth, pool_coco
    from lookaround_cli.evaluation.coco_eval import evaluate_boxes
    from lookaround_cli.labeling.map_consistency import measure_map_consistency
    from lookaround_cli.io.dataset import Dataset
    from lookaround_cli.labeling.pipeline import run_label

    t0 = time.time()

    def log(msg: str) -> None:
        print(f"{time.time() - t0:7.0f} s  {msg}", flush=True)

    md_path, json_path = args.out.with_suffix(".md"), args.out.with_suffix(".json")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(md_path, (f"# Label-free consistency vs mAP@50\n\n## Protocol\n\n{PROTOCOL}\n\n(results pending)\n").encode())
    dsets = [Dataset(d) for d in held_out_datasets(args.work, args.steps, log)]
    dets = detectors(args.runs)
    test_sets = sorted((args.runs[0] / "test").iterdir())
    off = json.loads((args.runs[0] / "offtheshelf" / "result.json").read_text())
    checks = {str(r): json.loads((r / "offtheshelf" / "result.json").read_text())["map50"] for r in args.runs}
    rows = []
    for d in dets:
        w = Path(d["weights"])
        key = {"weights": str(w.resolve()), "size": w.stat().st_size, "mtime": w.stat().st_mtime, "version": __version__}
        row_cache = args.work / "rows" / f"{d['name']}.json"
        if row_cache.is_file() and json.loads(row_cache.read_text()).get("key") == key:
            rows.append(json.loads(row_cache.read_text())["row"])
            log(f"{d['name']}: reused {row_cache}")
            continue
        log(f"{d['name']}: detect + score ({d['weights']})")
        if d["test_map50"] is None:
            if Path(d["weights"]).resolve() == Path(OFF_THE_SHELF[0]).resolve():
                d["test_map50"] = off["map50"]
            else:
                d["test_map50"] = evaluate_on(d["weights"], test_sets, f"cr-{d['name']}", args.work / "test_eval" / d["name"], 1)["map50"]
        det = Detector.from_weights(d["weights"], config=InferenceConfig(batch_size=2, precision="fp32", threads=1))
        own, shared, parts = [], [], []
        for ds in dsets:
            name = f"cr-{d['name']}"
            gt = load_ground_truth(ds)
            res, _ = detector_results(ds, det, name, gt)
            parts.append((gt, res))
            own.append(measure_map_consistency(ds, name))
            shared_labels = ds.root / "labels" / "cr-shared-reconciliation.json"
            if not shared_labels.is_file():
                run_label(ds, f"cr-{Path(OFF_THE_SHELF[0]).stem}", shared_labels, overwrite=True)
            shared.append(measure_map_consistency(ds, name, labels=shared_labels))
        g, r = pool_coco(parts)
        s_own, s_shared = pooled(own), pooled(shared)
        rows.append({**{k: v for k, v in d.items() if k != "weights"}, "weights": d["weights"],
                     "heldout_map50": evaluate_boxes(g, r).map50,
                     "consistency": s_own["consistency"], "consistency_shared": s_shared["consistency"],
                     "agreement_median": s_own["agreement_median"], "detection_rate_mean": s_own["detection_rate_mean"],
                     "instances": s_own["instances"], "instances_shared": s_shared["instances"],
                     "own": s_own, "shared": s_shared})
        write_json_atomic(row_cache, {"key": key, "row": rows[-1]})
        log(f"  test mAP@50 {100 * rows[-1]['test_map50']:.2f}, held-out mAP@50 {100 * rows[-1]['heldout_map50']:.2f}, "
            f"consistency {rows[-1]['consistency']}, shared {rows[-1]['consistency_shared']}")
    stats: dict[str, dict[str, Any]] = {}
    for ref in ("test_map50", "heldout_map50"):
        for sc in SCORES:
            st = spearman_with_ci(np.array([r[sc] if r[sc] is not None else np.nan for r in rows]), np.array([r[ref] for r in rows]))
            st["verdict"] = verdict(st)
            stats[f"{sc}~{ref}"] = st
    base = next(r for r in rows if r["name"] == Path(OFF_THE_SHELF[0]).stem)
    signs = {}
    for sc in ("consistency", "consistency_shared"):
        cells = [r for r in rows if r["kind"].startswith("cell") and r[sc] is not None and base[sc] is not None]
        agree = [np.sign(r[sc] - base[sc]) == np.sign(r["test_map50"] - base["test_map50"]) for r in cells]
        signs[sc] = {"cells": len(cells), "sign_agrees": int(sum(agree)), "share": (sum(agree) / len(cells)) if cells else None}
    maps = np.array([r["test_map50"] for r in rows])
    doc = {"created_by": f"lookaround {__version__}", "protocol": PROTOCOL, "held_out": list(HELD_OUT), "steps": args.steps,
           "frames": sum(len(ds) for ds in dsets), "runs": [str(r) for r in args.runs], "offtheshelf_check": checks,
           "test_sets": [str(t) for t in test_sets], "detectors": rows, "spearman": stats, "fine_tune_sign": signs,
           "test_map50_spread": [float(maps.min()), float(maps.max())], "wall_s": round(time.time() - t0, 1)}
    write_json_atomic(json_path, doc)
    write_bytes_atomic(md_path, markdown(doc).encode())
    write_bytes_atomic(args.out.with_suffix(".png"), scatter_png(doc))
    log(f"wrote {md_path}")
    return 0


def scatter_png(doc: dict[str, Any]) -> bytes:
    """Two panels: the own-map and the shared-instance consistency against test mAP@50, one marker per detector."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.8))
    FigureCanvasAgg(fig)
    kinds = sorted({r["kind"] for r in doc["detectors"]})
    for k, (sc, title) in enumerate((("consistency", "own map"), ("consistency_shared", "shared instances"))):
        ax = fig.add_subplot(1, 2, k + 1)
        for j, kind in enumerate(kinds):
            rs = [r for r in doc["detectors"] if r["kind"] == kind and r[sc] is not None]
            ax.scatter([100 * r["test_map50"] for r in rs], [r[sc] for r in rs], label=kind.replace("cell Look Around / ", ""),
                       marker="osD^v<>"[j % 7], s=28)
        st = doc["spearman"][f"{sc}~test_map50"]
        ax.set_title(f"{title}: Spearman rho {st['rho']:.2f}" if st["rho"] is not None else title, fontsize=9)
        ax.set_xlabel("test mAP@50 (%)")
        ax.set_ylabel("label-free consistency")
        ax.grid(True, alpha=0.3)
        if k == 0:
            ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return buf.getvalue()


def markdown(doc: dict[str, Any]) -> str:
    """The report: protocol first, then the table and the correlations."""
    def pct(x: float | None) -> str:
        return "n/a" if x is None else f"{100 * x:.2f}"

    def num(x: float | None) -> str:
        return "n/a" if x is None else f"{x:.3f}"

    lines = ["# Label-free consistency vs mAP@50", "", "## Protocol", "", doc["protocol"], "", "## Result", "",
             f"{len(doc['detectors'])} detectors; held-out frames: {doc['frames']} ({', '.join(doc['held_out'])}, "
             f"{doc['steps']} frontier steps each). Test mAP@50 spread: {pct(doc['test_map50_spread'][0])} - "
             f"{pct(doc['test_map50_spread'][1])}. Off-the-shelf mAP@50 in each run (a check that the runs share "
             f"one test set): {', '.join(pct(v) for v in doc['offtheshelf_check'].values())}.", "",
             "| score | vs | Spearman rho | 95 % bootstrap | p | pairs ordered alike | reading |",
             "|---|---|---:|---|---:|---:|---|"]
    # the picture beside this file (consistency_rank.png)
    lines[-2:-2] = ["![consistency against test mAP@50](consistency_rank.png)", ""]
    for key, st in doc["spearman"].items():
        sc, ref = key.split("~")
        ci = "n/a" if not st.get("ci95") else f"[{st['ci95'][0]:.2f}, {st['ci95'][1]:.2f}]"
        lines.append(f"| {sc} | {ref.replace('_map50', ' mAP@50')} | {num(st['rho'])} | {ci} | {num(st['p'])} | "
                     f"{pct(st.get('pairs_concordant'))} % | {st['verdict']} |")
    lines += ["", "Did fine-tuning help? Cells whose score change from `compact_source` has the sign of their test "
              "mAP@50 change: " + "; ".join(f"{k}: {v['sign_agrees']} of {v['cells']}" for k, v in doc["fine_tune_sign"].items()), "",
              "| detector | kind | test mAP@50 | held-out mAP@50 | consistency (own map) | instances | consistency (shared) | "
              "agreement (median) | detection rate (mean) |", "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in sorted(doc["detectors"], key=lambda r: -r["test_map50"]):
        lines.append(f"| {r['name']} | {r['kind']} | {pct(r['test_map50'])} | {pct(r['heldout_map50'])} | {num(r['consistency'])} | "
                     f"{r['instances']} | {num(r['consistency_shared'])} | {num(r['agreement_median'])} | "
                     f"{num(r['detection_rate_mean'])} |")
    lines += ["", f"Written by {doc['created_by']}; the last invocation took {doc['wall_s']:.0f} s (detectors scored by earlier "
              "invocations are reused from `--work`); every number is in `consistency_rank.json`.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
