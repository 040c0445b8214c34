"""``lookaround eval``: box mAP of predictions or of a detector, and pseudo-label precision/recall (argument handling only)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from lookaround_cli.cli.app import app
from lookaround_cli.cli.detect_cmd import rate_progress, split_names
from lookaround_cli.cli.progress import console
from lookaround_cli.errors import InputError


@app.command(name="eval", no_args_is_help=True)
def eval_cmd(
    gt: Optional[Path] = typer.Option(None, "--gt", help="Ground-truth COCO JSON (default with --dataset: DATASET/annotations/ground_truth.json)."),
    pred: Optional[Path] = typer.Option(None, "--pred", help="Predictions: COCO results list, or a COCO label file (e.g. labels/METHOD.json: also scores label precision/recall)."),
    weights: Optional[str] = typer.Option(None, "--weights", "-w", help="Evaluate a detector checkpoint on --dataset instead (runs/reuses `detect`)."),
    dataset: Optional[Path] = typer.Option(None, "--dataset", help="Dataset to run --weights on."),
    detector: Optional[str] = typer.Option(None, "--detector", "-d", help="Detections name for --weights (default: checkpoint stem)."),
    arch: Optional[str] = typer.Option(None, "--arch", help="Architecture of a plain state_dict."),
    classes: Optional[str] = typer.Option(None, "--classes", help="Evaluate these ground-truth classes only, comma-separated."),
    iou: float = typer.Option(0.5, "--iou", help="IoU threshold of the label precision/recall."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Report folder (default: DATASET/reports/eval-NAME, or beside --pred)."),
    batch_size: int = typer.Option(2, "--batch-size", "-b", min=1, help="Images per forward pass (--weights)."),
    device: str = typer.Option("auto", "--device", help="auto, cpu, cuda (--weights)."),
    precision: str = typer.Option("auto", "--precision", help="auto, fp32, bf16 (--weights)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Recompute cached detections made with other settings."),
) -> None:
    """Box mAP@50 and mAP@[.5:.95], overall and per class (JSON, Markdown, PNG plots)."""
    from lookaround_cli.evaluation.coco_eval import evaluate_boxes, read_coco
    from lookaround_cli.evaluation.label_quality import label_quality
    from lookaround_cli.evaluation.report import write_report

    if (pred is None) == (weights is None):
        raise InputError("pass exactly one of --pred PRED.json or --weights CKPT (with --dataset DIR)")
    inputs: dict[str, str] = {}
    if weights is not None:
        if dataset is None:
            raise InputError("--weights needs --dataset DIR (the frames to run the detector on)")
        from lookaround_cli.detection.config import InferenceConfig
        from lookaround_cli.detection.inference import Detector
        from lookaround_cli.evaluation.checkpoint_eval import detector_results
        from lookaround_cli.io.dataset import Dataset

        ds = Dataset(dataset)
        gt = gt or ds.annotation_path()
        gt_obj = read_coco(gt, "ground truth")
        name = detector or (Path(weights).stem if weights.upper() != "DEFAULT" else f"coco-{arch or 'maskrcnn_resnet50_fpn'}")
        det = Detector.from_weights(weights, None, arch, None, InferenceConfig(batch_size=batch_size, device=device, precision=precision))
        with rate_progress(f"detect {name}", "frames") as update:
            pred_obj, cache = detector_results(ds, det, name, gt_obj, overwrite, progress=lambda d, t: update(d, t), gt_where=str(gt))
        out = out or ds.root / "reports" / f"eval-{name}"
        inputs = {"ground truth": str(gt), "weights": str(weights), "dataset": str(ds.root), "detections": str(cache.root)}
    else:
        if gt is None:
            raise InputError("--pred needs --gt GT.json")
        assert pred is not None
        gt_obj = read_coco(gt, "ground truth")
        pred_obj = read_coco(pred, "predictions")
        out = out or pred.parent / f"eval-{pred.stem}"
        inputs = {"ground truth": str(gt), "predictions": str(pred)}
    result = evaluate_boxes(gt_obj, pred_obj, list(split_names(classes) or ()) or None)
    quality = label_quality(gt_obj, pred_obj, iou) if isinstance(pred_obj, dict) else None
    paths = write_report(out, result, quality, title="lookaround eval", inputs=inputs)
    from rich.table import Table

    table = Table(title=f"box AP (mAP@50 {100 * result.map50:.2f}, mAP@[.5:.95] {100 * result.map:.2f})")
    for col in ("class", "AP@50", "AP@[.5:.95]", "GT", "pred"):
        table.add_column(col, justify="left" if col == "class" else "right")
    for c in result.per_class:
        table.add_row(c.name, "n/a" if c.ap50 is None else f"{100 * c.ap50:.2f}", "n/a" if c.ap is None else f"{100 * c.ap:.2f}",
                      str(c.num_gt), str(c.num_pred))
    console.print(table)
    if quality is not None:
        o = quality.overall
        console.print(f"labels at IoU {iou}: precision {100 * (o.precision or 0):.2f}, recall {100 * (o.recall or 0):.2f} "
                      f"({o.tp} TP of {o.labels} labels, {o.gt} GT)")
    for n in result.notes:
        console.print(f"[yellow]note:[/] {n}")
    console.print(f"report: {paths['markdown']}")
