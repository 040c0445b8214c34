"""Training callbacks: the metrics files (per-step JSONL and CSV, per-epoch JSONL), the loss-curve
PNG, and progress display."""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from lookaround_cli.io.atomic import write_bytes_atomic

#: Columns of ``metrics.csv`` (every per-term loss, in a fixed order).
STEP_COLUMNS = (
    "epoch", "step", "lr", "images", "seconds", "images_per_s", "loss_total",
    "loss_objectness", "loss_rpn_box_reg", "loss_classifier", "loss_box_reg", "loss_mask", "loss_triplet",
    "loss_cls_hard", "loss_cls_soft", "triplet_anchors",
)


class TrainCallback:
    """Hooks :func:`lookaround_cli.detection.engine.train` calls on rank 0; override what you need.

    ``on_start`` gets the run's plan (images, steps_per_epoch, total_steps, epochs, accumulation,
    start_epoch, step, data report, device, model_config, new_classes); ``on_step`` each optimiser
    step's record (epoch, step, lr, images, seconds, images_per_s, every loss term); ``on_epoch``
    each epoch's record (epoch, steps, mean losses, ``val_map50`` and ``val`` when validated), after
    the epoch's checkpoint is saved.
    """

    def on_start(self, info: dict[str, Any]) -> None:
        """The run is about to train."""

    def on_step(self, rec: dict[str, Any]) -> None:
        """An optimiser step finished."""

    def on_epoch(self, rec: dict[str, Any]) -> None:
        """An epoch finished (and was validated and saved)."""


class ProgressHooks(TrainCallback):
    """Plain functions as callbacks (progress display); ``on_step`` also gets ``total_steps`` and
    ``epochs`` from the start record.

    Args:
        on_start / on_step / on_epoch: called with the records (None: not called).
    """

    def __init__(self, on_start: Callable[[dict[str, Any]], None] | None = None,
                 on_step: Callable[[dict[str, Any]], None] | None = None,
                 on_epoch: Callable[[dict[str, Any]], None] | None = None) -> None:
        self._start, self._step, self._epoch = on_start, on_step, on_epoch
        self._plan: dict[str, Any] = {}

    def on_start(self, info: dict[str, Any]) -> None:
        self._plan = {"total_steps": info["total_steps"], "epochs": info["epochs"]}
        if self._start is not None:
            self._start(info)

    def on_step(self, rec: dict[str, Any]) -> None:
        if self._step is not None:
            self._step({**rec, **self._plan})

    def on_epoch(self, rec: dict[str, Any]) -> None:
        if self._epoch is not None:
            self._epoch(rec)


class CallbackList(TrainCallback):
    """Several callbacks called in order.

    Args:
        callbacks: the callbacks (empty on non-zero DDP ranks).
    """

    def __init__(self, callbacks: list[TrainCallback]) -> None:
        self.callbacks = list(callbacks)

    def on_start(self, info: dict[str, Any]) -> None:
        for cb in self.callbacks:
            cb.on_start(info)

    def on_step(self, rec: dict[str, Any]) -> None:
        for cb in self.callbacks:
            cb.on_step(rec)

    def on_epoch(self, rec: dict[str, Any]) -> None:
        for cb in self.callbacks:
            cb.on_epoch(rec)


class MetricsLog(TrainCallback):
    """Appends step and epoch records under ``out_dir`` (``metrics.jsonl``, ``metrics.csv``,
    ``epochs.jsonl``) and redraws ``loss_curve.png`` after every epoch.

    Args:
        out_dir: the training output folder.
        enabled: False on non-zero DDP ranks (nothing is written).
        resume_epoch: when resuming after ``resume_epoch`` finished epochs, drop the records of later
            (unfinished) epochs first so the logs never hold an epoch twice.
    """

    def __init__(self, out_dir: Path, enabled: bool = True, resume_epoch: int | None = None) -> None:
        self.out = Path(out_dir)
        self.enabled = enabled
        self.steps_path = self.out / "metrics.jsonl"
        self.csv_path = self.out / "metrics.csv"
        self.epochs_path = self.out / "epochs.jsonl"
        if not enabled:
            return
        self.out.mkdir(parents=True, exist_ok=True)
        if resume_epoch is None:
            for p in (self.steps_path, self.csv_path, self.epochs_path):
                p.unlink(missing_ok=True)
        else:
            self._truncate(resume_epoch)
        if not self.csv_path.exists():
            with open(self.csv_path, "w", newline="") as f:
                csv.writer(f).writerow(STEP_COLUMNS)

    def _truncate(self, finished: int) -> None:
        steps = [r for r in self.read(self.steps_path) if int(r.get("epoch", 0)) < finished]
        epochs = [r for r in self.read(self.epochs_path) if int(r.get("epoch", 0)) < finished]
        write_bytes_atomic(self.steps_path, "".join(json.dumps(r) + "\n" for r in steps).encode())
        write_bytes_atomic(self.epochs_path, "".join(json.dumps(r) + "\n" for r in epochs).encode())
        lines = [",".join(STEP_COLUMNS)] + [",".join("" if r.get(c) is None else str(r.get(c)) for c in STEP_COLUMNS) for r in steps]
        write_bytes_atomic(self.csv_path, ("\n".join(lines) + "\n").encode())

    @staticmethod
    def read(path: Path) -> list[dict[str, Any]]:
        """The records of a JSONL file (a torn last line is ignored)."""
        if not Path(path).is_file():
            return []
        out = []
        for line in Path(path).read_text().splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return out

    def step(self, rec: dict[str, Any]) -> None:
        if not self.enabled:
            return
        with open(self.steps_path, "a") as f:
            f.write(json.dumps(rec) + "\n")
        with open(self.csv_path, "a", newline="") as f:
            csv.writer(f).writerow(["" if rec.get(c) is None else rec.get(c) for c in STEP_COLUMNS])

    def epoch(self, rec: dict[str, Any]) -> None:
        if not self.enabled:
            return
        with open(self.epochs_path, "a") as f:
            f.write(json.dumps(rec) + "\n")

    def on_step(self, rec: dict[str, Any]) -> None:
        self.step(rec)

    def on_epoch(self, rec: dict[str, Any]) -> None:
        self.epoch(rec)
        self.plot()

    def plot(self, path: Path | None = None) -> Path | None:
        """Write the loss-curve PNG (see :func:`plot_metrics`); nothing on non-zero ranks."""
        if not self.enabled:
            return None
        return plot_metrics(self.out, path)


def _smooth(y: "Any", win: int) -> "Any":
    """Moving average that does not sag at the ends (averages over the samples present)."""
    import numpy as np

    if win <= 1:
        return y
    ok = ~np.isnan(y)
    k = np.ones(win)
    num = np.convolve(np.where(ok, y, 0.0), k, mode="same")
    den = np.convolve(ok.astype(float), k, mode="same")
    return np.where(den > 0, num / np.maximum(den, 1e-12), np.nan)


def plot_metrics(out_dir: Path | str, path: Path | str | None = None) -> Path | None:
    """Loss curves (each term, smoothed) against optimiser steps, plus validation mAP@50 if any,
    from ``out_dir/metrics.jsonl`` and ``epochs.jsonl``; written to ``path`` (default
    ``out_dir/loss_curve.png``). Returns the path, or None when there are no steps yet.
    """
    out = Path(out_dir)
    steps = MetricsLog.read(out / "metrics.jsonl")
    if not steps:
        return None
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.ticker import MaxNLocator

    epochs = MetricsLog.read(out / "epochs.jsonl")
    has_val = any(e.get("val_map50") is not None for e in epochs)
    fig, axes = plt.subplots(1, 2 if has_val else 1, figsize=(11 if has_val else 7, 4), squeeze=False)
    ax = axes[0, 0]
    x = np.array([r["step"] for r in steps])
    win = max(1, len(steps) // 50)

    def series(key: str) -> "Any":
        return np.array([np.nan if r.get(key) is None else r[key] for r in steps], float)

    hard, soft = series("loss_cls_hard"), series("loss_cls_soft")
    soft_differs = bool(np.nanmax(np.abs(hard - soft) / np.maximum(np.abs(hard), 1e-6)) > 1e-4) if not np.all(np.isnan(soft)) else False
    for key in ("loss_total", "loss_classifier", "loss_box_reg", "loss_mask", "loss_objectness",
                "loss_rpn_box_reg", "loss_triplet", "loss_cls_hard", "loss_cls_soft"):
        if key in ("loss_cls_hard", "loss_cls_soft") and not soft_differs:
            continue
        y = series(key)
        if np.all(np.isnan(y)):
            continue
        ax.plot(x, _smooth(y, win), lw=2 if key == "loss_total" else 1, label=key)
    ax.set_xlabel("optimiser step")
    ax.set_ylabel(f"loss (moving average of {win} steps)" if win > 1 else "loss")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("training losses")
    if has_val:
        ax2 = axes[0, 1]
        ev = [(e["epoch"] + 1, e["val_map50"]) for e in epochs if e.get("val_map50") is not None]
        ax2.plot([a for a, _ in ev], [100 * b for _, b in ev], "o-")
        ax2.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax2.set_xlabel("epoch")
        ax2.set_ylabel("validation mAP@50 (%)")
        ax2.grid(alpha=0.3)
        ax2.set_title("validation")
    path = Path(path) if path else out / "loss_curve.png"
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())
    return path
