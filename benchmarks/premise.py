"""The paper's premise, measured: does the off-the-shelf detector disagree with itself across the robot's views?

Issue 19's acceptance figures, for the view-dependent family (``viewdep-target`` scenes, the detector
``compact_viewdep.pt`` trained on photo-like views of ``viewdep-source`` scenes) beside the old
``shifted`` family and its detector ``compact_source.pt``, on the same scene seeds (unseen by every
detector: they were trained on seeds 1-20 and validated on seed 50). The family ``viewdep-wide`` is a
second detector of the same world, ``compact_viewdep_wide.pt`` (a wider photo distribution), measured
on the ``viewdep`` family's very scenes and frames (``--families viewdep-wide`` adds its row and leaves
the others as they are in ``premise.json``):

1. explored frames: ``lookaround sim record --policy frontier`` (300 steps, the paper's episode),
   detections of the family's detector, then the premise measurement
   (:mod:`lookaround_cli.evaluation.view_agreement`, pooled over the scenes: per-object median view
   agreement, share of objects seen in >= 3 views whose modal class is right, the breakdown by
   distance, angle to the front, truncation and occlusion);
2. pseudo-labels of the explored frames: ``lookaround label`` with reconciliation and with
   self-training, precision and recall against ground truth at IoU 0.5 (pooled counts);
3. mAP@50 of the detector on 100 random robot viewpoints (``sim testset``) and on 100 photo-like
   views (``sim photos``) of each scene;
4. the ``gt-noisy`` stand-in fitted to (1) (``--fit-noise``, for each view-dependent family run): its
   parameters are written beside the detector (``data_samples/detector/<name>_noise.json``), its report
   to ``benchmarks/results/premise_noise_fit[_<family>].json``, and its own measurement on the same
   frames is reported beside the detector's.

Protocol (written before the run): nothing is tuned here. The scene seeds are fixed
(``--seeds``, default 100 101 102 for the acceptance table; ``--val-seeds`` 200 201 are the
validation scenes any setting would be chosen on); every command runs with its defaults, the label
methods with their defaults. Uncertainty: per-scene figures are reported beside the pooled ones.

Run (from the repository root; about 5 minutes per scene and family on 2 busy cores)::

    .venv/bin/python -m benchmarks.premise [--work DIR] [--families viewdep viewdep-wide shifted] [--seeds 100 101 102]

Writes ``benchmarks/results/premise.{json,md}`` and, per family, ``premise_<family>.png`` (agreement
and accuracy against each viewing factor) and ``premise_<family>_agreement.md`` (the full measurement).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import RESULTS, ROOT, WORK

FAMILIES: dict[str, dict[str, str]] = {
    "viewdep": {"style": "viewdep-target", "weights": "data_samples/detector/compact_viewdep.pt", "name": "compact_viewdep"},
    "shifted": {"style": "shifted", "weights": "data_samples/detector/compact_source.pt", "name": "compact_source"},
    # a second detector on the viewdep family's own scenes and frames (``data``): only its detections,
    # labels (file names prefixed with the detector) and evaluations are computed
    "viewdep-wide": {"style": "viewdep-target", "weights": "data_samples/detector/compact_viewdep_wide.pt",
                     "name": "compact_viewdep_wide", "data": "viewdep"},
    # a third: the wide photos plus a long tail of other sides, lower cameras and half-hidden subjects
    "viewdep-longtail": {"style": "viewdep-target", "weights": "data_samples/detector/compact_viewdep_longtail.pt",
                         "name": "compact_viewdep_longtail", "data": "viewdep"},
}
STEPS = 300
TEST_VIEWS = 100


def data_dir(fam: str) -> str:
    """The work sub-folder holding a family's explored frames and test sets (shared by detectors of one world)."""
    return FAMILIES[fam].get("data", fam)


def run(args: list[str], log: Path) -> None:
    """Run a ``lookaround`` command (one torch thread), appending its output to ``log``; raise on failure."""
    env = dict(os.environ, OMP_NUM_THREADS="1", LOOKAROUND_THREADS="1")
    cmd = [sys.executable, "-m", "lookaround_cli", *args]
    with open(log, "a") as f:
        f.write("$ " + " ".join(cmd) + "\n")
        f.flush()
        r = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
    if r.returncode:
        raise SystemExit(f"failed ({r.returncode}): {' '.join(args)}; see {log}")


def prepare(fam: str, seed: int, work: Path, log: Path, tests: bool = True) -> None:
    """What needs no detector: the scene, its explored frames and (``tests``) its two test sets."""
    f = FAMILIES[fam]
    sc = work / "scenes" / f"{f['style']}-{seed}"
    if not (sc / "scene.json").is_file():
        run(["sim", "scene", "--style", f["style"], "--seed", str(seed), "--out", str(sc)], log)
    ex = work / data_dir(fam) / f"explore-{seed}"
    if not (ex / "dataset.json").is_file():
        run(["sim", "record", str(sc), "--format", "dataset", "--policy", "frontier", "--steps", str(STEPS),
             "--seed", str(seed), "--out", str(ex)], log)
    for kind, cmd in (("robot", "testset"), ("photos", "photos")) if tests else ():
        ds = work / data_dir(fam) / f"{kind}-{seed}"
        if not (ds / "dataset.json").is_file():
            run(["sim", cmd, str(sc), "--n", str(TEST_VIEWS), "--seed", str(seed), "--out", str(ds)], log)


def scene_pipeline(fam: str, seed: int, work: Path, log: Path) -> dict[str, Any]:
    """Every step for one scene of one family (each skipped when its output exists)."""
    f = FAMILIES[fam]
    sc = work / "scenes" / f"{f['style']}-{seed}"
    prepare(fam, seed, work, log)
    ex = work / data_dir(fam) / f"explore-{seed}"
    if not (ex / "detections" / f["name"]).exists():
        run(["detect", str(ex), "--weights", f["weights"], "--detector", f["name"]], log)
    out: dict[str, Any] = {"seed": seed, "explored_frames": STEPS + 1}
    for method in ("reconciliation", "self-training"):
        lab = ex / "labels" / (f"{f['name']}-{method}.json" if "data" in f else f"{method}.json")
        summ = lab.with_name(lab.stem + ".summary.json")
        if not summ.is_file():
            run(["label", str(ex), "--detections", f["name"], "--method", method, "--out", str(lab), "--no-artefacts",
                 "--overwrite"], log)
        q = json.loads(summ.read_text())["quality"]["labels"]["overall"]
        out[method] = {k: q[k] for k in ("tp", "labels", "gt", "precision", "recall")}
    for kind, cmd in (("robot", "testset"), ("photos", "photos")):
        ds = work / data_dir(fam) / f"{kind}-{seed}"
        if not (ds / "dataset.json").is_file():
            run(["sim", cmd, str(sc), "--n", str(TEST_VIEWS), "--seed", str(seed), "--out", str(ds)], log)
        ev = ds / "reports" / f"eval-{f['name']}"
        if not (ev / "metrics.json").is_file():
            run(["eval", "--weights", f["weights"], "--dataset", str(ds), "--detector", f["name"], "--precision", "fp32",
                 "--out", str(ev), "--overwrite"], log)
        m = json.loads((ev / "metrics.json").read_text())
        out[f"map50_{kind}"] = round(100.0 * float(_map50(m)), 2)
    return out


def _map50(metrics: dict) -> float:
    """mAP@50 (0..1) of a ``lookaround eval`` metrics.json."""
    return float(metrics["boxes"]["map50"])


def pooled_agreement(fam: str, seeds: list[int], work: Path, detections: str | None = None) -> Any:
    """The premise measurement over several scenes' explored frames (object ids made unique per scene)."""
    from lookaround_cli.evaluation.view_agreement import measure_view_agreement

    name = detections or FAMILIES[fam]["name"]
    results = [measure_view_agreement(work / data_dir(fam) / f"explore-{seed}", name) for seed in seeds]
    res = _pool(results)
    res.inputs.update({"dataset": f"{fam}: explored frames of seeds {seeds}", "detections": name, "frames": len(seeds) * (STEPS + 1)})
    return res, {seed: r.summary for seed, r in zip(seeds, results)}


def explore_and_detect(fam: str, seed: int, work: Path, log: Path) -> Path:
    """Only the explored frames and their detections (validation scenes)."""
    f = FAMILIES[fam]
    sc = work / "scenes" / f"{f['style']}-{seed}"
    if not (sc / "scene.json").is_file():
        run(["sim", "scene", "--style", f["style"], "--seed", str(seed), "--out", str(sc)], log)
    ex = work / data_dir(fam) / f"explore-{seed}"
    if not (ex / "dataset.json").is_file():
        run(["sim", "record", str(sc), "--format", "dataset", "--policy", "frontier", "--steps", str(STEPS),
             "--seed", str(seed), "--out", str(ex)], log)
    if not (ex / "detections" / f["name"]).exists():
        run(["detect", str(ex), "--weights", f["weights"], "--detector", f["name"]], log)
    return ex


def _pool(results: list[Any]) -> Any:
    from lookaround_cli.evaluation.view_agreement import Views, analyse_views

    parts = [r.views for r in results]
    pooled = Views(*(np.concatenate([getattr(p, a) + (1_000_000 * k if a == "object_id" else 0) for k, p in enumerate(parts)])
                     for a in ("frame", "object_id", "ref_class", "pred_class", "iou", "probs")),
                   {f: np.concatenate([p.factors[f] for p in parts]) for f in parts[0].factors})
    return analyse_views(pooled, results[0].classes)


def noise_model_path(fam: str) -> Path:
    """Where the stand-in fitted to a family's detector lives: beside the detector, ``<name>_noise.json``."""
    return ROOT / "data_samples" / "detector" / f"{FAMILIES[fam]['name']}_noise.json"


def noise_fit_results(fam: str) -> Path:
    """The fit's report: ``premise_noise_fit.json`` for ``viewdep`` (the first fit), else ``premise_noise_fit_<family>.json``."""
    return RESULTS / ("premise_noise_fit.json" if fam == "viewdep" else f"premise_noise_fit_{fam}.json")


def fit_and_compare(fam: str, val_seeds: list[int], test_seeds: list[int], work: Path, log: Path) -> dict:
    """Fit the gt-noisy stand-in to family ``fam``'s detector on the validation scenes' explored frames; measure it
    beside the detector on the test scenes'."""
    from lookaround_cli.detection.sources import GroundTruth, NoisyGroundTruthSource
    from lookaround_cli.evaluation.noise_fit import fit_factor_noise
    from lookaround_cli.evaluation.view_agreement import FACTOR_TITLES, _default_bins, measure_view_agreement
    from lookaround_cli.viz.agreement import bin_label
    from lookaround_cli.io.atomic import write_json_atomic
    from lookaround_cli.io.dataset import Dataset

    f = FAMILIES[fam]
    val = [measure_view_agreement(explore_and_detect(fam, s, work, log), f["name"]) for s in val_seeds]
    bins = _default_bins()
    model, rep = fit_factor_noise(_pool(val).views, len(val[0].classes), bins,
                                  source=f"{f['name']} on viewdep-target explored frames, seeds {val_seeds}")
    model_path = noise_model_path(fam)
    write_json_atomic(model_path, model.to_dict())
    measured = {"detector": [], "fitted gt-noisy": [], "old gt-noisy": []}
    for s in test_seeds:
        ds = Dataset(work / data_dir(fam) / f"explore-{s}")
        gt = GroundTruth.load(ds, val[0].classes, ds.annotation_path("ground_truth"))
        measured["detector"].append(measure_view_agreement(ds, f["name"]))
        measured["fitted gt-noisy"].append(measure_view_agreement(ds, NoisyGroundTruthSource(gt, ds, 0, {"model": str(model_path)})))
        measured["old gt-noisy"].append(measure_view_agreement(ds, NoisyGroundTruthSource(gt, ds, 0)))
    pooled = {k: _pool(v).to_dict() for k, v in measured.items()}
    keys = ("view_detection_rate", "view_accuracy", "agreement_median", "modal_correct_share", "entropy_median")
    L = [f"Fitted on the explored frames of validation scenes {val_seeds} (detector `{f['name']}`), measured on those of the "
         f"test scenes {test_seeds}; the model is `{model_path.relative_to(ROOT)}` "
         f"(object_sigma {model.object_sigma}, confuser share {model.confuser_share}).", "",
         "| measured on the test scenes | " + " | ".join(keys) + " |", "|---|" + "---:|" * len(keys)]
    for k, d in pooled.items():
        L.append(f"| {k} | " + " | ".join(_n(d["summary"].get(x)) for x in keys) + " |")
    for fac in pooled["detector"]["factors"]:
        L += ["", f"By {FACTOR_TITLES[fac]}: detection rate / accuracy (%)", "",
              "| bin | views | detector | fitted gt-noisy | old gt-noisy |", "|---|---:|---:|---:|---:|"]
        rows = {k: {(r["lo"], r["hi"]): r for r in d["factors"].get(fac, [])} for k, d in pooled.items()}
        for key, r in rows["detector"].items():
            cells = []
            for k in pooled:
                q = rows[k].get(key)
                cells.append(f"{_p(q['detection_rate'])} / {_p(q['accuracy'])}" if q else "-")
            L.append(f"| {bin_label(*key)} | {r['views']} | " + " | ".join(cells) + " |")
    out = {"model": model.to_dict(), "fit_report": rep, "val_seeds": val_seeds, "test_seeds": test_seeds,
           "measured": {k: {"summary": d["summary"], "factors": d["factors"]} for k, d in pooled.items()}, "markdown": "\n".join(L)}
    write_json_atomic(noise_fit_results(fam), out)
    return out


def write_agreement(res: Any, stem: str, title: str) -> dict:
    from lookaround_cli.evaluation.view_agreement import markdown_report
    from lookaround_cli.io.atomic import write_bytes_atomic
    from lookaround_cli.viz.agreement import plot_factor_breakdown

    doc = res.to_dict()
    write_bytes_atomic(RESULTS / f"{stem}.png", plot_factor_breakdown(doc["factors"], title=title))
    write_bytes_atomic(RESULTS / f"{stem}_agreement.md", markdown_report(doc, title=title).encode())
    return doc


def summarise(fam: str, rows: list[dict], doc: dict) -> dict:
    s = doc["summary"]
    tot = {m: {k: sum(r[m][k] for r in rows) for k in ("tp", "labels", "gt")} for m in ("reconciliation", "self-training")}
    for m, t in tot.items():
        t["precision"] = round(t["tp"] / max(t["labels"], 1), 4)
        t["recall"] = round(t["tp"] / max(t["gt"], 1), 4)
    robot = [r["map50_robot"] for r in rows]
    photos = [r["map50_photos"] for r in rows]
    return {"family": fam, **FAMILIES[fam], "objects": s["objects"], "agreement_median": s["agreement_median"],
            "modal_correct_share": s["modal_correct_share"], "view_detection_rate": s["view_detection_rate"],
            "view_accuracy": s["view_accuracy"], "entropy_median": s["entropy_median"],
            "map50_robot_mean": round(float(np.mean(robot)), 2), "map50_photos_mean": round(float(np.mean(photos)), 2),
            "map50_gap": round(float(np.mean(photos) - np.mean(robot)), 2), "labels": tot, "per_scene": rows}


def markdown(doc: dict) -> str:
    L = ["# The premise, measured (issue 19)", "", f"`{doc['command']}`", "",
         f"Explored frames: `sim record --policy frontier --steps {STEPS}` in each scene; test sets: {TEST_VIEWS} random robot "
         f"viewpoints (`sim testset`) and {TEST_VIEWS} photo-like views (`sim photos`) of the same scenes. Scene seeds "
         f"{doc['seeds']} (unseen by every detector). Machine of the last run: {doc['machine']}.", "",
         "| family | detector | objects (>= 3 views) | view agreement (median) | modal class right | view detection rate | "
         "view accuracy | mAP@50 robot views | mAP@50 photo-like views | gap | reconciliation labels P / R | self-training labels P / R |",
         "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for f in doc["families"].values():
        rc, st = f["labels"]["reconciliation"], f["labels"]["self-training"]
        L.append(f"| {f['style']} | `{Path(f['weights']).name}` | {f['objects']} | {_n(f['agreement_median'])} | "
                 f"{_p(f['modal_correct_share'])} % | {_p(f['view_detection_rate'])} % | {_p(f['view_accuracy'])} % | "
                 f"{f['map50_robot_mean']} | {f['map50_photos_mean']} | {f['map50_gap']} | "
                 f"{_p(rc['precision'])} / {_p(rc['recall'])} % | {_p(st['precision'])} / {_p(st['recall'])} % |")
    L += [""] + [f"- {f['style']} / `{f['name']}` rows: `{f['command']}`" for f in doc["families"].values() if f.get("command")]
    L += ["", "Targets (issue 19, view-dependent family): view agreement <= 0.70 with modal class right >= 60 %; mAP@50 on "
          "robot views 20-45 and >= 10 points below photo-like views; reconciliation labels above self-training in both "
          "precision and recall; render >= 40 fps (benchmarks/results/render.md).", "", "## Per scene", "",
          "| family | detector | seed | agreement (median) | modal right | mAP@50 robot | mAP@50 photos | recon P / R | self-training P / R |",
          "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for f in doc["families"].values():
        for r in f["per_scene"]:
            a = f["agreement_per_scene"][str(r["seed"])]
            rc, st = r["reconciliation"], r["self-training"]
            L.append(f"| {f['style']} | `{f['name']}` | {r['seed']} | {_n(a['agreement_median'])} | {_p(a['modal_correct_share'])} % | "
                     f"{r['map50_robot']} | {r['map50_photos']} | {_p(rc['precision'])} / {_p(rc['recall'])} | "
                     f"{_p(st['precision'])} / {_p(st['recall'])} |")
    if doc.get("noise_fit"):
        L += ["", "## The gt-noisy stand-in fitted to the measurement", "", doc["noise_fit"]["markdown"]]
    for fam, fit in doc.get("noise_fits", {}).items():
        L += ["", f"## The gt-noisy stand-in fitted to `{FAMILIES[fam]['name']}`", "", fit["markdown"]]
    L += ["", "Pictures: `premise_<family>.png` (agreement, accuracy and detection rate against each viewing factor); full "
          "measurements: `premise_<family>_agreement.md`.", ""]
    return "\n".join(L)


def _p(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.1f}"


def _n(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--work", type=Path, default=WORK / "premise")
    ap.add_argument("--families", nargs="+", default=list(FAMILIES), choices=list(FAMILIES))
    ap.add_argument("--seeds", nargs="+", type=int, default=[100, 101, 102])
    ap.add_argument("--fit-noise", action="store_true",
                    help="fit the gt-noisy stand-in to each view-dependent family's detector (data_samples/detector/<name>_noise.json)")
    ap.add_argument("--prepare-only", action="store_true", help="only scenes, explored frames and test sets (no detector needed)")
    ap.add_argument("--val-seeds", nargs="+", type=int, default=[200, 201],
                    help="validation scenes: the stand-in is fitted on their explored frames, compared on --seeds'")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    log = args.work / "commands.log"
    t0 = time.time()
    doc: dict[str, Any] = {"command": "python -m benchmarks.premise " + " ".join(sys.argv[1:]), "seeds": args.seeds,
                           "machine": f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}", "families": {}}
    prev = RESULTS / "premise.json"
    if prev.is_file():  # keep the families not rerun this time
        old = json.loads(prev.read_text())
        doc["families"] = {k: v for k, v in old.get("families", {}).items() if k not in args.families}
        if old.get("noise_fit") and not (args.fit_noise and "viewdep" in args.families):
            doc["noise_fit"] = old["noise_fit"]
        doc["noise_fits"] = {k: v for k, v in old.get("noise_fits", {}).items() if not (args.fit_noise and k in args.families)}
    if args.prepare_only:
        for fam in args.families:
            for seed in args.seeds:
                prepare(fam, seed, args.work, log)
            for seed in args.val_seeds if args.fit_noise else ():
                prepare(fam, seed, args.work, log, tests=False)
        return
    for fam in args.families:
        rows = []
        for seed in args.seeds:
            rows.append(scene_pipeline(fam, seed, args.work, log))
            print(fam, rows[-1], flush=True)
        res, per_scene = pooled_agreement(fam, args.seeds, args.work)
        adoc = write_agreement(res, f"premise_{fam}", f"{FAMILIES[fam]['style']} explored frames, {FAMILIES[fam]['name']}")
        doc["families"][fam] = dict(summarise(fam, rows, adoc), agreement_per_scene={str(k): v for k, v in per_scene.items()},
                                    factors=adoc["factors"], command=doc["command"], machine=doc["machine"])
        if args.fit_noise and FAMILIES[fam]["style"].startswith("viewdep"):
            fit = fit_and_compare(fam, args.val_seeds, args.seeds, args.work, log)
            if fam == "viewdep":
                doc["noise_fit"] = fit
            else:
                doc.setdefault("noise_fits", {})[fam] = fit
    doc["wall_s"] = round(time.time() - t0, 1)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "premise.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    (RESULTS / "premise.md").write_text(markdown(doc))
    print(markdown(doc))


if __name__ == "__main__":
    main()
