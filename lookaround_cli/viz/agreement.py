"""Pictures of the view-agreement measurement: agreement, accuracy and detection rate against each viewing factor."""

from __future__ import annotations

import io
import math
from typing import Any

#: Factor -> axis title (the keys of :data:`lookaround_cli.evaluation.view_agreement.FACTORS`).
TITLES = {"distance_m": "viewing distance (m)", "front_angle_deg": "angle to the object's front (deg)",
          "box_inside": "share of the box inside the image\n(truncation; 1 = none)",
          "mask_visible": "visible share of the mask\n(occlusion; 1 = none)"}


def bin_label(lo: float, hi: float | None) -> str:
    """A bin's name for tables and plots: ``[lo, hi)``, open-ended above; a top edge just over 1 or 180 reads as 1 or 180."""
    if hi is None or not math.isfinite(hi):
        return f">= {lo:g}"
    for top in (1.0, 180.0):
        if top < hi <= top * 1.001:
            return f"{lo:g} - {top:g}"
    return f"{lo:g} - {hi:g}"


def plot_factor_breakdown(factors: dict[str, list[dict[str, Any]]], title: str = "") -> bytes:
    """One panel per factor: agreement, accuracy and detection rate (%) per bin, views per bin as grey bars.

    Args:
        factors: factor -> per-bin rows with ``lo``, ``hi`` (None = open), ``views``, ``agreement``,
            ``accuracy``, ``detection_rate`` (fractions or None), as in ``agreement.json``.
        title: figure title.

    Returns:
        PNG bytes (a placeholder panel saying so when no factor is known).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = list(factors)
    n = max(len(names), 1)
    fig = Figure(figsize=(4.2 * n, 3.8))
    FigureCanvasAgg(fig)
    if not names:
        ax = fig.add_subplot(1, 1, 1)
        ax.text(0.5, 0.5, "no viewing factor recorded in the ground truth", ha="center", va="center")
        ax.set_axis_off()
    for k, f in enumerate(names):
        rows = factors[f]
        ax = fig.add_subplot(1, n, k + 1)
        x = list(range(len(rows)))
        bars = ax.twinx()
        bars.bar(x, [r["views"] for r in rows], color="0.85", width=0.8, zorder=0)
        bars.set_ylabel("views", color="0.5")
        bars.tick_params(axis="y", colors="0.5")
        ax.set_zorder(bars.get_zorder() + 1)
        ax.patch.set_visible(False)
        for key, style, label in (("agreement", "o-", "agreement"), ("accuracy", "s--", "accuracy"),
                                  ("detection_rate", "^:", "detected")):
            ys = [None if r[key] is None else 100 * r[key] for r in rows]
            ax.plot([xi for xi, y in zip(x, ys) if y is not None], [y for y in ys if y is not None], style, label=label)
        ax.set_ylim(0, 105)
        ax.set_xticks(x)
        ax.set_xticklabels([bin_label(r["lo"], r["hi"]) for r in rows], rotation=35, ha="right", fontsize=8)
        ax.set_xlabel(TITLES.get(f, f), fontsize=9)
        if k == 0:
            ax.set_ylabel("% of detected views (agreement, accuracy)\n% of views (detected)", fontsize=8)
            ax.legend(fontsize=7, loc="best", framealpha=0.8)
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()
