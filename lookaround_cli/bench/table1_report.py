"""Table I outputs: ``table1.json`` (every number), ``table1.md`` (the paper's shape), and pictures
(trajectories side by side, disagreement maps, sample pseudo-labels, a bar chart)."""

from __future__ import annotations

import io
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from lookaround_cli import __version__
from lookaround_cli.bench.config import config_to_dict
from lookaround_cli.io.atomic import write_bytes_atomic, write_json_atomic

PAPER = {"off_the_shelf": 40.33, "note": "paper, Table I (Habitat/Gibson, Mask R-CNN R50-FPN, 7,500 frames per policy)"}


def cell_stats(results: list[dict], row: str, column: str) -> dict[str, Any] | None:
    """Mean, sample standard deviation and per-seed values (mAP@50, %) of one cell."""
    vals = sorted(((r["seed"], 100 * r["map50"]) for r in results if r["row"] == row and r["column"] == column))
    if not vals:
        return None
    xs = np.array([v for _, v in vals])
    return {"mean": float(xs.mean()), "std": float(xs.std(ddof=1)) if len(xs) > 1 else None, "n": len(xs),
            "seeds": {int(s): float(v) for s, v in vals}}


def _fmt(st: dict[str, Any] | None) -> str:
    if st is None:
        return "-"
    if st["n"] > 1:
        return f"{st['mean']:.2f} ± {st['std']:.2f} (n={st['n']})"
    return f"{st['mean']:.2f}"


def _label_counts(label_stats: dict, row: str, seed: int, column: str) -> dict[str, Any]:
    """A row's pseudo-labels pooled over its explore scenes, scored against the true labels of the same
    frames (IoU 0.5, class-aware): ``precision``, ``recall``, ``labels`` and, per class, ``tp`` /
    ``labels`` / ``gt`` counts."""
    per_scene = label_stats.get(row, {}).get(seed, {}).get(column, {})
    tp = lab = gt = 0
    per_class: dict[str, dict[str, int]] = {}
    for s in per_scene.values():
        q = (s.get("quality") or {}).get("labels") or {}
        if q.get("overall"):
            o = q["overall"]
            tp, lab, gt = tp + o["tp"], lab + o["labels"], gt + o["gt"]
        for name, c in (q.get("per_class") or {}).items():
            acc = per_class.setdefault(name, {"tp": 0, "labels": 0, "gt": 0})
            for k in acc:
                acc[k] += int(c[k])
    return {"precision": tp / lab if lab else None, "recall": tp / gt if gt else None, "labels": lab,
            "per_class": per_class}


def _ap(values: list[float | None]) -> str:
    """Mean AP (%) of the given per-seed values; ``-`` when the class had no AP (absent from the test set)."""
    xs = [v for v in values if v is not None and not math.isnan(v)]
    return f"{100 * float(np.mean(xs)):.1f}" if xs else "-"


def _per_class_lines(doc: dict[str, Any]) -> list[str]:
    """``table1.md``'s per-class section: AP@50 of every cell, and what the labels hold of each class."""
    cols, names = doc["config"]["columns"], list(doc["off_the_shelf"].get("per_class", {}))
    if not names:
        return []
    head = " | ".join(names)
    lines = ["## Per class", "",
             "Box AP@50 (%) per class on the test set; cells with several seeds give the mean over them.", "",
             f"| detector | {head} |", "|---|" + "---:|" * len(names),
             "| off-the-shelf | " + " | ".join(_ap([doc["off_the_shelf"]["per_class"][n]]) for n in names) + " |"]
    for row in doc["rows"]:
        for col in cols:
            rs = [r for r in doc["cells"] if r["row"] == row and r["column"] == col]
            if rs:
                lines.append(f"| {row} / {col} | " + " | ".join(_ap([r["per_class"].get(n) for r in rs]) for n in names) + " |")
    lab_col = "reconciliation" if "reconciliation" in cols else next((c for c in cols if c != "ground-truth"), None)
    if lab_col is not None:
        lines += ["", f"Pseudo-labels of the {lab_col} column per class (first seed, pooled over the explore scenes): "
                  "correct labels / labels / true objects in the frames (IoU 0.5, class-aware). A class the labels never "
                  "hold can only be kept, not learnt, by label-free fine-tuning.", "",
                  f"| exploration policy | {head} |", "|---|" + "---:|" * len(names)]
        for row in doc["rows"]:
            pc = (doc["labels"].get(row, {}).get(lab_col) or {}).get("per_class") or {}
            lines.append(f"| {row} | " + " | ".join(
                f"{pc[n]['tp']} / {pc[n]['labels']} / {pc[n]['gt']}" if n in pc else "-" for n in names) + " |")
    return lines + [""]


def markdown(doc: dict[str, Any]) -> str:
    """``table1.md``."""
    cfg = doc["config"]
    cols = cfg["columns"]
    lines = ["# Table I on the lookaround simulator", "",
             f"Box mAP@50 (%) on {doc['test']['images']} views of {len(cfg['test_scenes'])} unseen test scenes "
             f"({', '.join(cfg['test_scenes'])}; {doc['test']['gt_boxes']} ground-truth boxes) of the off-the-shelf "
             f"detector fine-tuned on the frames each policy collected in {', '.join(cfg['explore_scenes'])} "
             f"({doc['frames_per_row']} frames per row), labelled by each method.", "",
             f"**Off-the-shelf detector** (`{cfg['detector']}`, trained on source-style scenes only): "
             f"**{100 * doc['off_the_shelf']['map50']:.2f}** mAP@50 (the paper: {PAPER['off_the_shelf']}).", "",
             "| exploration policy | " + " | ".join(c.replace("-", " ") for c in cols) + " |",
             "|---|" + "---:|" * len(cols)]
    for row in doc["rows"]:
        cells = [doc["table"].get(row, {}).get(c) for c in cols]
        lines.append(f"| {row} | " + " | ".join(_fmt(c) for c in cells) + " |")
    lines += ["", "Cells with n > 1: mean ± sample standard deviation over seeds (exploration start poses, sensor noise "
              "and fine-tuning seed all change with the seed). Gains over the off-the-shelf detector:", ""]
    base = 100 * doc["off_the_shelf"]["map50"]
    lines += ["| exploration policy | " + " | ".join(c.replace("-", " ") for c in cols) + " |", "|---|" + "---:|" * len(cols)]
    for row in doc["rows"]:
        cells = [doc["table"].get(row, {}).get(c) for c in cols]
        lines.append(f"| {row} | " + " | ".join("-" if c is None else f"{c['mean'] - base:+.2f}" for c in cells) + " |")
    lines += ["", "## What each policy collected and how good its pseudo-labels are", "",
              "Exploration (first seed, summed over the explore scenes): disagreement collected online (sum of the "
              "top-down disagreement map, nats x 5 cm cells), explored area. Pseudo-labels: precision / recall at IoU 0.5 "
              "against the true labels of the same frames (never used for training except in the ground-truth column).", "",
              "| exploration policy | frames | disagreement | explored m² | path m | " +
              " | ".join(f"{c} P / R (labels)" for c in cols if c != "ground-truth") + " |",
              "|---|---:|---:|---:|---:|" + "---:|" * len([c for c in cols if c != "ground-truth"])]
    for row in doc["rows"]:
        e = doc["exploration"].get(row, {})
        lab = doc["labels"].get(row, {})
        pr = []
        for c in cols:
            if c == "ground-truth":
                continue
            q = lab.get(c)
            pr.append("-" if not q or q["precision"] is None else f"{100 * q['precision']:.0f} / {100 * (q['recall'] or 0):.0f} ({q['labels']})")
        lines.append(f"| {row} | {e.get('frames', '-')} | {e.get('disagreement', float('nan')):.0f} | "
                     f"{e.get('explored_m2', float('nan')):.1f} | {e.get('path_m', float('nan')):.1f} | " + " | ".join(pr) + " |")
    lines += [""] + _per_class_lines(doc)
    lines += ["## Per cell", "", "| row | column | seed | mAP@50 | mAP@[.5:.95] | train images/s | steps | report |",
              "|---|---|---:|---:|---:|---:|---:|---|"]
    for r in sorted(doc["cells"], key=lambda r: (doc["rows"].index(r["row"]), cols.index(r["column"]), r["seed"])):
        lines.append(f"| {r['row']} | {r['column']} | {r['seed']} | {100 * r['map50']:.2f} | {100 * r['map']:.2f} | "
                     f"{r['train']['images_per_s']:.2f} | {r['train']['steps']} | `{r['report']}` |")
    lines += ["", "## Pictures", ""] + [f"- `{p}`" for p in doc["pictures"]]
    stages = ", ".join(f"{k} {v:.0f} s" for k, v in doc["timings"].items())
    lines += ["", f"Preset `{doc['preset']}`, lookaround {doc['version']}, wall time {doc['wall_s'] / 60:.1f} min over all "
              f"invocations that built this folder{f' (single-process stages: {stages}; the rest is fine-tuning and evaluation)' if stages else ''}. "
              f"Command: `{doc['command']}`; every number and the resolved config are in `table1.json`."]
    if doc.get("timing_note"):
        lines += ["", f"Timing note: {doc['timing_note']}."]
    lines += [""]
    return "\n".join(lines)


def _panel(images: list[tuple[str, Path]], path: Path, title: str) -> Path | None:
    """Images side by side with titles, as one PNG."""
    images = [(t, p) for t, p in images if p.is_file()]
    if not images:
        return None
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from lookaround_cli.io.dataset import read_rgb

    pics = [read_rgb(p) for _, p in images]
    h = 5.0 if max(im.shape[1] / im.shape[0] for im in pics) < 1.6 else 3.6
    fig = Figure(figsize=(max(4.0, sum(h * im.shape[1] / im.shape[0] for im in pics) + 0.3 * len(pics)), h + 0.8))
    FigureCanvasAgg(fig)
    for i, ((t, _), im) in enumerate(zip(images, pics)):
        ax = fig.add_subplot(1, len(images), i + 1)
        ax.imshow(im)
        ax.set_title(t)
        ax.axis("off")
    fig.suptitle(title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    write_bytes_atomic(path, buf.getvalue())
    return path


def _bars(doc: dict[str, Any], path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cols, rows = doc["config"]["columns"], doc["rows"]
    fig = Figure(figsize=(1.6 + 1.4 * len(cols) * max(1, len(rows)) / 2, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    w = 0.8 / max(1, len(rows))
    for i, row in enumerate(rows):
        m = [(doc["table"][row].get(c) or {}).get("mean", math.nan) for c in cols]
        s = [(doc["table"][row].get(c) or {}).get("std") or 0.0 for c in cols]
        ax.bar(np.arange(len(cols)) + (i - (len(rows) - 1) / 2) * w, m, w, yerr=s, label=row, capsize=3)
    ax.axhline(100 * doc["off_the_shelf"]["map50"], color="k", ls="--", lw=1, label="off-the-shelf")
    ax.set_xticks(np.arange(len(cols)), [c.replace("-", " ") for c in cols])
    ax.set_ylabel("mAP@50 (%) on the unseen test scenes")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    write_bytes_atomic(path, buf.getvalue())
    return path


def pictures(run: Any, rows: list[str], columns: list[str]) -> list[str]:
    """Trajectories of each policy in one scene side by side, their disagreement maps, sample pseudo-labels."""
    from lookaround_cli.bench.table1 import slug

    cfg = run.cfg
    pic = run.out / "pictures"
    pic.mkdir(parents=True, exist_ok=True)
    scene = cfg.picture_scene or cfg.explore_scenes[0]
    seed = cfg.seeds[0]
    out: list[Path | None] = []
    out.append(_panel([(r, run.log_dir(r, seed, scene) / "trajectory.png") for r in rows], pic / "trajectories.png",
                      f"trajectories in {scene} (ground-truth top-down view; goals as crosses)"))
    out.append(_panel([(r, run.log_dir(r, seed, scene) / "explore" / "topdown.png") for r in rows], pic / "explored_maps.png",
                      f"the robot's own maps in {scene}: explored area, path and goals; final disagreement"))
    lab_col = "reconciliation" if "reconciliation" in columns else next((c for c in columns if c != "ground-truth"), None)
    if lab_col is not None:
        dis = []
        for r in rows:
            found = sorted((run.data_dir(r, seed, scene) / "maps" / lab_col).rglob("disagreement_topdown.png"))
            if found:
                dis.append((r, found[0]))
        out.append(_panel(dis, pic / "disagreement_maps.png", f"top-down disagreement of the 3D instances ({lab_col} map) in {scene}"))
        samples = sorted((run.data_dir(rows[-1], seed, scene) / "maps" / lab_col).rglob("samples/frame_*.png"))
        for k, p in enumerate(samples[:: max(1, len(samples) // 3)][:3]):
            dst = pic / f"pseudo_labels_{slug(rows[-1])}_{k}.png"
            shutil.copyfile(p, dst)
            out.append(dst)
    return [str(p.relative_to(run.out)) for p in out if p is not None]


def _relative(path: str, root: Path) -> str:
    """``path`` relative to the run folder when it is inside it (outputs stay valid when the folder moves)."""
    try:
        return str(Path(path).resolve().relative_to(root.resolve()))
    except ValueError:
        return path


def write_outputs(run: Any, off: dict, results: list[dict], explore_stats: dict, label_stats: dict, key_rows: list[str],
                  preset: str, wall_s: float, command: str | None = None, timing_note: str | None = None) -> dict[str, Any]:
    """Write ``table1.json``, ``table1.md`` and ``pictures/``; returns the JSON document.

    ``timing_note`` (from ``timings.json``) says what the wall time leaves out, e.g. reused work.
    """
    cfg = run.cfg
    rows = [r.name for r in cfg.rows]
    seed = cfg.seeds[0]
    table = {r: {c: cell_stats(results, r, c) for c in cfg.columns} for r in rows}
    results = [{**r, **{k: _relative(r[k], run.out) for k in ("report", "model") if k in r}} for r in results]
    off = {**off, "report": _relative(off.get("report", ""), run.out)}
    exploration = {}
    for r in rows:
        summ = explore_stats.get(r, {}).get(seed, [])
        exploration[r] = {"frames": sum(s["frames"] for s in summ), "disagreement": sum(s.get("disagreement", 0.0) for s in summ),
                          "explored_m2": sum(s.get("explored_m2", 0.0) for s in summ),
                          "path_m": sum(s.get("path_m", 0.0) for s in summ), "per_scene": summ}
    labels: dict[str, dict[str, Any]] = {}
    for r in rows:
        labels[r] = {}
        for c in cfg.columns:
            if c == "ground-truth":
                continue
            labels[r][c] = _label_counts(label_stats, r, seed, c)
    doc: dict[str, Any] = {
        "format": "lookaround-table1", "version": __version__, "preset": preset, "config": config_to_dict(cfg),
        "off_the_shelf": off, "paper": PAPER, "rows": rows, "key_rows": key_rows, "table": table,
        "frames_per_row": exploration[rows[0]]["frames"] if rows else 0,
        "test": {"images": off["num_images"], "gt_boxes": off["num_gt"]},
        "exploration": exploration, "labels": labels, "cells": results, "timings": run.timings, "wall_s": round(wall_s, 1),
        "timing_note": timing_note, "pictures": [], "command": command or "lookaround bench table1" + (" --quick" if preset == "quick" else ""),
    }
    doc["pictures"] = pictures(run, rows, list(cfg.columns)) + [str(_bars(doc, run.out / "pictures" / "table1.png").relative_to(run.out))]
    write_json_atomic(run.out / "table1.json", doc)
    write_bytes_atomic(run.out / "table1.md", markdown(doc).encode())
    return doc
