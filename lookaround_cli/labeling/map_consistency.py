"""A label-free consistency score: how consistently a detector labels the voxel map's 3D instances across views.

No ground truth. The map's instances, projected into every frame with the occlusion test, are the
*views* (exactly what ``lookaround label`` writes: one label per instance and frame, with its
``instance_id`` and the instance's class, the *consensus class*). Each view is matched to the frame's
detections as in the premise measurement (:mod:`lookaround_cli.evaluation.view_agreement`: one-to-one,
any class, IoU >= ``iou``, detections scoring >= ``score_threshold``). Per instance seen in at least
``min_views`` frames:

- detection rate: views with a matched detection / views;
- agreement: matched views whose class is the consensus class / matched views;
- consistent-view share: views with a matched detection *of the consensus class* / views (the
  product of the two; the headline ``consistency`` is its mean over instances);
- the modal class of the matched views, and the entropy of their pooled class distribution.

By default the instances come from the scored detections' own map (labels made with the default
reconciliation settings); ``labels`` takes instances from an existing label file instead, e.g. the
off-the-shelf detector's, so that two detectors (before and after fine-tuning) are scored on the
same objects. (The score lives in ``labeling`` because it runs the labeller; the matching and the
per-object statistics are the premise measurement's.)

How far to trust it: the consensus is the detector's own, so a detector that is consistently wrong
scores as well as one that is consistently right, and one that detects little is not punished by
the agreement alone (the consistent-view share is). ``benchmarks/consistency_rank.md`` reports how
well it ranks detectors against true mAP@50 on the simulator.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lookaround_cli import __version__
from lookaround_cli.config_override import override
from lookaround_cli.detection.sources import DetectionSource, open_source
from lookaround_cli.errors import InputError
from lookaround_cli.evaluation.view_agreement import (VIEW_COLUMNS, AgreementConfig, ObjectStats, Views, _mean, _median,
                                                      check_report_dir, collect_frame, object_statistics)
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.labeling.config import LabelConfig
from lookaround_cli.labeling.pipeline import run_label

FORMAT = "lookaround-map-consistency"
VERSION = 1
Progress = Callable[[str, int, int], None]


@dataclass
class ConsistencyConfig:
    """Settings of the label-free score.

    Attributes:
        iou: IoU a detection needs to match an instance's projection. Our choice 0.3 with box IoU:
            an instance's projection is the splatted outline of 5 cm voxels, not a sharp mask; with
            ground-truth detections (a perfect detector) on the bundled sample log the detection
            rate is 0.95 at box IoU 0.3, 0.81 at box 0.5 and 0.70 at mask 0.5 (chosen there,
            label-free, not on test cells).
        match: ``"mask"`` or ``"box"`` IoU.
        score_threshold: detections scoring lower are ignored (0.5, the label methods' map threshold).
        min_views: instances seen in fewer frames are left out (3).
    """

    iou: float = 0.3
    match: str = "box"
    score_threshold: float = 0.5
    min_views: int = 3

    def matching(self) -> AgreementConfig:
        """The matching settings as the premise measurement takes them (validated)."""
        return AgreementConfig(iou=self.iou, match=self.match, score_threshold=self.score_threshold,
                               min_views=self.min_views).validate()


@dataclass
class ConsistencyResult:
    """The outcome of :func:`measure_map_consistency`.

    Attributes:
        classes: task classes (1..K).
        config: settings.
        views: every instance view (``ref_class`` = the consensus class).
        instances: statistics of the instances with at least ``min_views`` views.
        summary: headline numbers (``consistency`` first).
        per_class: consensus class -> the same numbers.
        inputs: dataset, detections, where the instances came from.
        notes: remarks.
    """

    classes: tuple[str, ...]
    config: ConsistencyConfig
    views: Views
    instances: ObjectStats
    summary: dict[str, Any]
    per_class: dict[str, dict[str, Any]]
    inputs: dict[str, Any]
    notes: list[str] = field(default_factory=list)

    def instance_rows(self) -> list[dict[str, Any]]:
        """One JSON row per scored instance."""
        o = self.instances
        name = lambda c: self.classes[c - 1] if 0 < c <= len(self.classes) else None  # noqa: E731
        cons = consistent_share(o)

        def r(x: float) -> float | None:
            return None if not np.isfinite(x) else round(float(x), 4)

        return [{"instance_id": int(o.object_id[i]), "consensus_class": name(int(o.ref_class[i])), "views": int(o.views[i]),
                 "detected": int(o.detected[i]), "detection_rate": r(o.detection_rate[i]), "agreement": r(o.ref_agreement[i]),
                 "consistent_share": r(cons[i]), "modal_class": name(int(o.modal_class[i])), "entropy": r(o.entropy[i])}
                for i in range(len(o))]

    def to_dict(self) -> dict[str, Any]:
        """The JSON document (``consistency.json``)."""
        return {"format": FORMAT, "version": VERSION, "created_by": f"lookaround {__version__}",
                "created_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                "inputs": self.inputs, "config": dataclasses.asdict(self.config), "classes": list(self.classes),
                "summary": self.summary, "per_class": self.per_class, "instances": self.instance_rows(),
                "notes": list(self.notes)}


def consistent_share(stats: ObjectStats) -> np.ndarray:
    """(U,) views with a matched detection of the reference class / views."""
    agree = np.nan_to_num(stats.ref_agreement, nan=0.0)
    return agree * stats.detected / np.maximum(stats.views, 1)


def summarise_instances(stats: ObjectStats) -> dict[str, Any]:
    """Headline numbers of scored instances."""
    cons = consistent_share(stats)
    return {"consistency": _mean(cons), "instances": len(stats), "instances_detected": int((stats.detected > 0).sum()),
            "views": int(stats.views.sum()), "views_detected": int(stats.detected.sum()),
            "agreement_median": _median(stats.ref_agreement), "agreement_mean": _mean(stats.ref_agreement),
            "detection_rate_mean": _mean(stats.detection_rate), "detection_rate_median": _median(stats.detection_rate),
            "consistent_share_median": _median(cons),
            "modal_is_consensus_share": float(np.mean(stats.modal_correct)) if len(stats) else None,
            "entropy_median": _median(stats.entropy)}


def _frame_of_images(coco: dict, dataset: Any) -> dict[int, int]:
    by_file = {r.rgb: r.index for r in dataset.records}
    out = {}
    for im in coco["images"]:
        idx = im.get("frame_index")
        if idx is None:
            idx = by_file.get(str(im.get("file_name", "")))
        if idx is not None and 0 <= int(idx) < len(dataset):
            out[int(im["id"])] = int(idx)
    return out


def collect_instance_views(dataset: Dataset, source: DetectionSource, labels: dict, config: ConsistencyConfig | None = None,
                           progress: Callable[[int, int], None] | None = None) -> Views:
    """Match every instance view of a label file to the frame's detections.

    Args:
        dataset: the dataset.
        source: detection source (:mod:`lookaround_cli.detection.sources`).
        labels: a ``lookaround label`` COCO document (annotations with ``instance_id``; ignore regions skipped).
        config: settings.
        progress: ``progress(done_frames, total_frames)``.

    Raises:
        InputError: labels without instance ids, or none of whose images is a dataset frame.
    """
    cfg = config or ConsistencyConfig()
    mcfg = cfg.matching()
    K = len(source.class_names)
    frame_of = _frame_of_images(labels, dataset)
    if labels["images"] and not frame_of:
        raise InputError("labels: no image matches a dataset frame (images[].frame_index or file_name); "
                         "were they made for another dataset?")
    per: dict[int, list[dict]] = {}
    for a in labels["annotations"]:
        if a.get("iscrowd", 0) or a.get("ignore_region"):
            continue
        if "instance_id" not in a:
            raise InputError(f"labels: annotation {a.get('id')} has no instance_id; use labels made by `lookaround label` "
                             "with a map method (reconciliation or seal)")
        f = frame_of.get(int(a["image_id"]))
        if f is not None:
            per.setdefault(f, []).append(a)
    cols: dict[str, list[np.ndarray]] = {k: [] for k in VIEW_COLUMNS}
    frames = sorted(per)
    for n, i in enumerate(frames):
        anns = per[i]
        intr = dataset.intrinsics(i)
        masks = np.stack([coco_io.segmentation_to_mask(a["segmentation"], intr.height, intr.width) for a in anns])
        boxes = np.array([a["bbox"] for a in anns], np.float64).reshape(-1, 4)
        collect_frame(cols, i, np.array([int(a["instance_id"]) for a in anns], np.int64),
                      np.array([int(a["category_id"]) for a in anns], np.int64), masks, boxes,
                      source.get(i, None), mcfg, K)
        if progress:
            progress(n + 1, len(frames))

    def cat(key: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
        return np.concatenate(cols[key]).astype(dtype) if cols[key] else np.zeros(shape, dtype)

    return Views(cat("frame", (0,), np.int64), cat("object_id", (0,), np.int64), cat("ref_class", (0,), np.int64),
                 cat("pred_class", (0,), np.int64), cat("iou", (0,), np.float64), cat("probs", (0, K + 1), np.float32))


def analyse_instance_views(views: Views, classes: tuple[str, ...], config: ConsistencyConfig | None = None,
                           inputs: dict[str, Any] | None = None, notes: list[str] | None = None) -> ConsistencyResult:
    """Per-instance and per-class numbers of instance views (no I/O)."""
    cfg = config or ConsistencyConfig()
    stats_all, _ = object_statistics(views, len(classes))
    keep = stats_all.views >= cfg.min_views
    stats = stats_all.select(keep)
    notes = list(notes or [])
    if (~keep).any():
        notes.append(f"{int((~keep).sum())} instance(s) seen in fewer than {cfg.min_views} frames are left out")
    if not len(stats):
        notes.append("no map instance is seen in enough frames: nothing to score")
    per_class = {name: summarise_instances(stats.select(stats.ref_class == c))
                 for c, name in enumerate(classes, start=1) if (stats.ref_class == c).any()}
    return ConsistencyResult(tuple(classes), cfg, views, stats, summarise_instances(stats), per_class, dict(inputs or {}), notes)


def measure_map_consistency(dataset: Dataset | Path | str, detections: str | DetectionSource, config: ConsistencyConfig | None = None,
                            labels: Path | str | dict | None = None, label_config: LabelConfig | None = None,
                            progress: Progress | None = None) -> ConsistencyResult:
    """The label-free consistency score of a detector on a dataset.

    Args:
        dataset: a :class:`~lookaround_cli.io.dataset.Dataset` or its folder.
        detections: a detection cache name (or ``gt``/``gt-noisy``), or a detection source.
        config: settings.
        labels: instances from this label file (path or COCO dict) instead of the detections' own map.
        label_config: :class:`~lookaround_cli.labeling.config.LabelConfig` of the own map (default:
            reconciliation with the defaults, no artefacts).
        progress: ``progress(stage, done, total)``; stages ``map`` (labelling) and ``score``.

    Raises:
        InputError: unknown detections, labels that do not fit the dataset or the detections' classes.
    """
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    cfg = config or ConsistencyConfig()
    cfg.matching()
    source = open_source(ds, detections, None) if isinstance(detections, str) else detections
    classes = tuple(source.class_names)
    notes: list[str] = []
    if labels is None:
        lcfg = override(label_config or LabelConfig(method="reconciliation"), {"artefacts": False})
        with tempfile.TemporaryDirectory(prefix="lookaround-consistency-") as tmp:
            res = run_label(ds, source, Path(tmp) / "instances.json", lcfg, overwrite=True,
                            progress=(lambda st, d, t: progress("map", d, t)) if progress else None)
            coco = res.coco
        how = "lookaround label defaults" if label_config is None else "the given label config"
        where: Any = {"own map": f"{lcfg.method} labels of these detections ({how})"}
    else:
        if isinstance(labels, dict):
            coco, where = coco_io.validate_coco(labels, "labels"), {"labels": "given document"}
        else:
            coco, where = coco_io.load_coco(labels), {"labels": str(labels)}
        names = [c["name"] for c in sorted(coco["categories"], key=lambda c: int(c["id"]))]
        if [n.lower() for n in names] != [c.lower() for c in classes]:
            raise InputError(f"labels {where['labels']}: classes ({', '.join(names)}) differ from the detections' "
                             f"({', '.join(classes)}); score detections made with the same class list")
    views = collect_instance_views(ds, source, coco, cfg, (lambda d, t: progress("score", d, t)) if progress else None)
    inputs = {"dataset": str(ds.root), "detections": source.describe(), "instances": where, "frames": len(ds)}
    return analyse_instance_views(views, classes, cfg, inputs, notes)


def markdown_report(doc: dict[str, Any]) -> str:
    """Markdown of a ``consistency.json`` document."""
    s, cfg = doc["summary"], doc["config"]
    det = doc["inputs"].get("detections", {})

    def pct(x: float | None) -> str:
        return "n/a" if x is None else f"{100 * x:.1f} %"

    def num(x: float | None, nd: int = 2) -> str:
        return "n/a" if x is None else f"{x:.{nd}f}"

    lines = ["# Label-free consistency score", "",
             f"- dataset: `{doc['inputs'].get('dataset')}` ({doc['inputs'].get('frames')} frames)",
             f"- detections: `{det.get('name') if isinstance(det, dict) else det}`",
             f"- instances: {'; '.join(f'{k}: `{v}`' for k, v in doc['inputs'].get('instances', {}).items())}",
             f"- matching: {cfg['match']} IoU >= {cfg['iou']}, any class, one-to-one, detections scoring >= "
             f"{cfg['score_threshold']}; instances seen in >= {cfg['min_views']} frames", "",
             f"**consistency {num(s['consistency'], 3)}** (mean over instances of the views with a matched detection of "
             "the instance's consensus class)", "",
             "| instances | detected | views | detection rate (mean) | agreement (median / mean) | consistent views (median) "
             "| entropy (median, nats) |",
             "|---:|---:|---:|---:|---:|---:|---:|",
             f"| {s['instances']} | {s['instances_detected']} | {s['views']} | {pct(s['detection_rate_mean'])} | "
             f"{num(s['agreement_median'])} / {num(s['agreement_mean'])} | {pct(s['consistent_share_median'])} | "
             f"{num(s['entropy_median'], 3)} |", "",
             "No ground truth is used: the consensus class is the map's, made from detections. A detector that is "
             "wrong the same way from every side scores as high as one that is right; compare detectors on the same "
             "instances (`--labels`) and read `docs/consistency.md` before trusting a ranking.", "",
             "## Per consensus class", "",
             "| class | instances | detection rate (mean) | agreement (median) | consistency |", "|---|---:|---:|---:|---:|"]
    for name, c in doc["per_class"].items():
        lines.append(f"| {name} | {c['instances']} | {pct(c['detection_rate_mean'])} | {num(c['agreement_median'])} | "
                     f"{num(c['consistency'], 3)} |")
    lines += ["", "## Instances", "", "| instance | consensus | views | detected | agreement | consistent views | modal | entropy |",
              "|---:|---|---:|---:|---:|---:|---|---:|"]
    for r in doc["instances"]:
        lines.append(f"| {r['instance_id']} | {r['consensus_class']} | {r['views']} | {r['detected']} | {num(r['agreement'])} | "
                     f"{pct(r['consistent_share'])} | {r['modal_class'] or '-'} | {num(r['entropy'], 3)} |")
    if doc.get("notes"):
        lines += ["", "## Notes", ""] + [f"- {n}" for n in doc["notes"]]
    lines += ["", f"Written by lookaround {__version__}; every number is in `consistency.json`.", ""]
    return "\n".join(lines)


def write_consistency_report(result: ConsistencyResult, out: Path | str, overwrite: bool = False) -> dict[str, Path]:
    """Write ``consistency.json`` and ``consistency.md`` into ``out`` (atomically).

    Raises:
        OutputExistsError: ``out`` holds something else, or an earlier report without ``overwrite``.
    """
    from lookaround_cli.io.atomic import write_bytes_atomic, write_json_atomic

    out = check_report_dir(out, overwrite, "consistency.json", FORMAT)
    out.mkdir(parents=True, exist_ok=True)
    doc = result.to_dict()
    paths = {"json": out / "consistency.json", "markdown": out / "consistency.md"}
    write_bytes_atomic(paths["markdown"], markdown_report(doc).encode())
    write_json_atomic(paths["json"], doc)
    return paths
