"""The summary printed (and recorded) at the end of ``lookaround label``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class LabelSummary:
    """What a labelling run produced.

    Attributes:
        method: the method.
        detections: the detection source name.
        frames: frames in the dataset.
        episodes: map groups (episodes, or one for the whole dataset).
        labels: pseudo-labels written.
        labels_per_frame: (mean, min, max) labels per frame.
        labels_per_class: class name -> labels.
        frames_labelled: frames with at least one label.
        frames_with_detections: frames where the detector had at least one detection (above the
            method's threshold).
        frames_gained: frames with labels but no detection (the detector saw nothing there).
        frames_lost: frames with detections but no label.
        ignore_regions: crowd annotations written for unsure detections (not labels).
        instances: 3D instances (None for self-training).
        instances_per_class: class name -> instances.
        mean_disagreement: mean entropy (nats) of the instances' consistent probabilities.
        reward: episode -> total of the top-down disagreement map (the policy's reward).
        quality: with ground truth: ``{"raw": ..., "labels": ...}`` precision/recall at IoU 0.5
            (:class:`lookaround_cli.evaluation.label_quality.LabelQuality` dicts).
        timing: stage -> seconds (and frames/s; ``projections``: frames projected, counting a frame
            projected again after the view-support drop twice).
        notes: remarks.
    """

    method: str
    detections: str
    frames: int
    episodes: int
    labels: int = 0
    labels_per_frame: tuple[float, int, int] = (0.0, 0, 0)
    labels_per_class: dict[str, int] = field(default_factory=dict)
    frames_labelled: int = 0
    frames_with_detections: int = 0
    frames_gained: int = 0
    frames_lost: int = 0
    ignore_regions: int = 0
    instances: int | None = None
    instances_per_class: dict[str, int] | None = None
    mean_disagreement: float | None = None
    reward: dict[str, float] = field(default_factory=dict)
    quality: dict[str, Any] | None = None
    timing: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @staticmethod
    def per_frame_stats(counts: np.ndarray) -> tuple[float, int, int]:
        """(mean, min, max) of per-frame counts."""
        c = np.asarray(counts, np.int64)
        return (float(c.mean()), int(c.min()), int(c.max())) if c.size else (0.0, 0, 0)

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method, "detections": self.detections, "frames": self.frames, "episodes": self.episodes,
            "labels": self.labels,
            "labels_per_frame": {"mean": self.labels_per_frame[0], "min": self.labels_per_frame[1], "max": self.labels_per_frame[2]},
            "labels_per_class": dict(self.labels_per_class), "frames_labelled": self.frames_labelled,
            "frames_with_detections": self.frames_with_detections, "frames_gained": self.frames_gained,
            "frames_lost": self.frames_lost, "ignore_regions": self.ignore_regions, "instances": self.instances, "instances_per_class": self.instances_per_class,
            "mean_disagreement": self.mean_disagreement, "reward": dict(self.reward), "quality": self.quality,
            "timing": dict(self.timing), "notes": list(self.notes),
        }

    def tables(self) -> list[Any]:
        """Rich renderables: the overview, and per class counts (and quality, with ground truth)."""
        from rich.table import Table

        t = Table(title=f"lookaround label: {self.method} from {self.detections}", show_header=False)
        t.add_column("what")
        t.add_column("value", justify="right")
        t.add_row("frames / map groups", f"{self.frames} / {self.episodes}")
        t.add_row("pseudo-labels", str(self.labels))
        m, lo, hi = self.labels_per_frame
        t.add_row("labels per frame (mean, min, max)", f"{m:.2f}, {lo}, {hi}")
        t.add_row("frames labelled / with detections", f"{self.frames_labelled} / {self.frames_with_detections}")
        t.add_row("frames gained (labels, no detection)", str(self.frames_gained))
        t.add_row("frames lost (detections, no label)", str(self.frames_lost))
        t.add_row("ignore regions (unsure detections)", str(self.ignore_regions))
        if self.instances is not None:
            t.add_row("3D instances", str(self.instances))
            t.add_row("mean disagreement (nats)", "-" if self.mean_disagreement is None else f"{self.mean_disagreement:.3f}")
            if self.reward:
                t.add_row("total disagreement (reward)", ", ".join(f"{k}: {v:.1f}" for k, v in self.reward.items()))
        for k in ("total_s", "fps"):
            if k in self.timing:
                t.add_row("time (s)" if k == "total_s" else "frames/s (whole run)", f"{self.timing[k]:.2f}" if k == "total_s" else f"{self.timing[k]:.1f}")
        c = Table(title="per class")
        c.add_column("class")
        if self.instances_per_class is not None:
            c.add_column("instances", justify="right")
        c.add_column("labels", justify="right")
        names = list(self.labels_per_class)
        for n in names:
            row = [n]
            if self.instances_per_class is not None:
                row.append(str(self.instances_per_class.get(n, 0)))
            row.append(str(self.labels_per_class.get(n, 0)))
            c.add_row(*row)
        out: list[Any] = [t, c]
        if self.quality:
            q = Table(title=f"against ground truth (box IoU >= {self.quality.get('iou', 0.5)})")
            for col in ("", "precision", "recall", "class-agnostic P", "class-agnostic R", "labels"):
                q.add_column(col, justify="right" if col else "left")

            def f(x: float | None) -> str:
                return "-" if x is None else f"{x:.3f}"

            for key, title in (("raw", "raw detections"), ("labels", f"{self.method} labels")):
                d = self.quality.get(key)
                if d:
                    o, a = d["overall"], d["class_agnostic"]
                    q.add_row(title, f(o["precision"]), f(o["recall"]), f(a["precision"]), f(a["recall"]), str(o["labels"]))
            out.append(q)
        return out
