"""Evaluation reports: ``metrics.json``, ``report.md``, ``ap_per_class.png``, ``pr_curves.png``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lookaround_cli.evaluation.coco_eval import EvalResult
from lookaround_cli.evaluation.label_quality import LabelQuality
from lookaround_cli.io.atomic import write_bytes_atomic, write_json_atomic


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100.0 * x:.2f}"


def markdown_report(result: EvalResult | None, quality: LabelQuality | None = None, title: str = "Evaluation",
                    inputs: dict[str, Any] | None = None) -> str:
    """A Markdown summary: inputs, overall mAP, per-class table, label precision/recall, notes."""
    lines = [f"# {title}", ""]
    for k, v in (inputs or {}).items():
        lines.append(f"- {k}: `{v}`")
    if inputs:
        lines.append("")
    if result is not None:
        lines += [f"**box mAP@50: {_pct(result.map50)}**, mAP@[.5:.95]: {_pct(result.map)} "
                  f"({result.num_images} images, {result.num_gt} ground-truth boxes, {result.num_pred} predictions)", "",
                  "| class | AP@50 | AP@[.5:.95] | GT | predictions |", "|---|---:|---:|---:|---:|"]
        for c in result.per_class:
            lines.append(f"| {c.name} | {_pct(c.ap50)} | {_pct(c.ap)} | {c.num_gt} | {c.num_pred} |")
        lines.append(f"| **all** | **{_pct(result.map50)}** | **{_pct(result.map)}** | {result.num_gt} | {result.num_pred} |")
        lines.append("")
    if quality is not None:
        lines += [f"## Labels vs ground truth (IoU >= {quality.iou})", "",
                  "| class | precision | recall | TP | labels | GT |", "|---|---:|---:|---:|---:|---:|"]
        for name, pc in quality.per_class.items():
            lines.append(f"| {name} | {_pct(pc.precision)} | {_pct(pc.recall)} | {pc.tp} | {pc.labels} | {pc.gt} |")
        o, a = quality.overall, quality.class_agnostic
        lines.append(f"| **all** | **{_pct(o.precision)}** | **{_pct(o.recall)}** | {o.tp} | {o.labels} | {o.gt} |")
        lines.append(f"| any class (localisation) | {_pct(a.precision)} | {_pct(a.recall)} | {a.tp} | {a.labels} | {a.gt} |")
        lines.append("")
    notes = (result.notes if result else []) + ([n for n in quality.notes if not result or n not in result.notes] if quality else [])
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    return "\n".join(lines)


def _save_fig(fig: Any, path: Path) -> None:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    write_bytes_atomic(path, buf.getvalue())


def plot_ap_bars(result: EvalResult, path: Path, title: str = "") -> None:
    """Per-class AP@50 bars (classes without ground truth are greyed and marked n/a)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [c.name for c in result.per_class]
    vals = [100 * (c.ap50 or 0.0) for c in result.per_class]
    fig, ax = plt.subplots(figsize=(max(4.0, 0.9 * len(names) + 2), 3.2))
    bars = ax.bar(names, vals, color=["tab:blue" if c.ap50 is not None else "lightgrey" for c in result.per_class])
    for b, c in zip(bars, result.per_class):
        ax.text(b.get_x() + b.get_width() / 2, b.get_height() + 1, "n/a" if c.ap50 is None else f"{100 * c.ap50:.1f}",
                ha="center", va="bottom", fontsize=8)
    ax.axhline(100 * result.map50, color="tab:red", ls="--", lw=1, label=f"mAP@50 {100 * result.map50:.1f}")
    ax.set_ylim(0, 105)
    ax.set_ylabel("AP@50 (%)")
    ax.set_title(title or "AP@50 per class")
    ax.legend(loc="upper right", fontsize=8)
    plt.setp(ax.get_xticklabels(), rotation=20, ha="right")
    _save_fig(fig, path)
    plt.close(fig)


def plot_pr_curves(result: EvalResult, path: Path, title: str = "") -> None:
    """Interpolated precision-recall curves at IoU 0.5, one per class with ground truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4))
    for c in result.per_class:
        if c.precision50 is not None:
            ax.plot(result.recall_thresholds, c.precision50, label=f"{c.name} ({100 * (c.ap50 or 0):.1f})")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_title(title or "precision-recall, IoU 0.5")
    ax.grid(alpha=0.3)
    if any(c.precision50 is not None for c in result.per_class):
        ax.legend(fontsize=7, loc="lower left")
    _save_fig(fig, path)
    plt.close(fig)


def write_report(out_dir: Path | str, result: EvalResult | None, quality: LabelQuality | None = None,
                 title: str = "Evaluation", inputs: dict[str, Any] | None = None) -> dict[str, Path]:
    """Write the JSON, Markdown and PNG outputs into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "metrics.json", "markdown": out / "report.md"}
    write_json_atomic(paths["json"], {"inputs": inputs or {}, "boxes": result.to_dict() if result else None,
                                      "labels": quality.to_dict() if quality else None})
    write_bytes_atomic(paths["markdown"], markdown_report(result, quality, title, inputs).encode())
    if result is not None:
        paths["ap_png"] = out / "ap_per_class.png"
        paths["pr_png"] = out / "pr_curves.png"
        plot_ap_bars(result, paths["ap_png"])
        plot_pr_curves(result, paths["pr_png"])
    return paths
