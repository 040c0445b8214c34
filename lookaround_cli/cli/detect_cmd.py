"""``lookaround detect``: run a detector over a dataset into its detection cache (argument handling only)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import typer

from lookaround_cli.cli.app import app, on_interrupt
from lookaround_cli.cli.progress import console
from lookaround_cli.errors import InputError


@contextmanager
def rate_progress(description: str, unit: str) -> Iterator[Callable[..., None]]:
    """Yield ``update(done, total, **fields)``: a rich bar with a rate in ``unit``/s and extra fields."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[rate]}"), TextColumn("{task.fields[extra]}"),
                  TimeElapsedColumn(), TimeRemainingColumn(), console=console, transient=False,
                  disable=not console.is_terminal) as prog:
        task = prog.add_task(description, total=None, rate="", extra="")

        def update(done: int, total: int, **fields: object) -> None:
            speed = prog.tasks[task].speed
            rate = f"{speed:6.2f} {unit}/s" if speed else ""
            extra = " ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in fields.items())
            prog.update(task, completed=done, total=total or None, rate=rate, extra=extra)

        yield update


def split_names(text: Optional[str]) -> Optional[tuple[str, ...]]:
    """``"couch,tv"`` -> ``("couch", "tv")``, or the names in a class-list file (None stays None)."""
    from lookaround_cli.classes import parse_class_list

    return parse_class_list(text)


@app.command(no_args_is_help=True)
def detect(
    dataset: Path = typer.Argument(..., help="Dataset folder."),
    weights: Optional[str] = typer.Option(None, "--weights", "-w", help="Detector checkpoint, or DEFAULT for torchvision's COCO weights (needs the network)."),
    import_file: Optional[Path] = typer.Option(None, "--import", help="Import another detector's predictions instead (COCO results JSON: RLE or polygon masks); needs --detector NAME."),
    export_file: Optional[Path] = typer.Option(None, "--export", help="Write the detections --detector NAME as COCO results JSON (the format --import reads) and stop."),
    ids_from: Optional[Path] = typer.Option(None, "--ids-from", help="--import: COCO file whose images/categories the numeric image_id/category_id refer to."),
    rest: str = typer.Option("background", "--rest", help="--import, detections with a score only: 1 - score goes to background (default) or is spread uniformly over background and the other classes."),
    drop_other_classes: bool = typer.Option(False, "--drop-other-classes", help="--import: skip detections of classes that are no task class (default: refuse them unless the file's categories declare them)."),
    box_masks: bool = typer.Option(False, "--box-masks", help="--import: use the filled box as mask of a detection without segmentation."),
    skip_unknown_images: bool = typer.Option(False, "--skip-unknown-images", help="--import: leave out detections on images that are no frame of the dataset (default: refuse them)."),
    detector: Optional[str] = typer.Option(None, "--detector", "-d", help="Name of the detections (DATASET/detections/NAME); default: the checkpoint's file stem."),
    arch: Optional[str] = typer.Option(None, "--arch", help="Architecture of a plain state_dict / DEFAULT: maskrcnn_resnet50_fpn (r50), maskrcnn_resnet50_fpn_v2 (r50v2), maskrcnn_mobilenet_v3_fpn (compact)."),
    classes: Optional[str] = typer.Option(None, "--classes", help="Task classes: names, comma-separated, or a file (one per line, JSON, COCO categories, YOLO data YAML); default: the paper's six for COCO detectors, else the detector's own."),
    class_names: Optional[str] = typer.Option(None, "--class-names", help="Class names of a plain non-COCO state_dict (or, with --import, of category_id 1..S), comma-separated or a file, label order."),
    batch_size: int = typer.Option(2, "--batch-size", "-b", min=1, help="Images per forward pass."),
    device: str = typer.Option("auto", "--device", help="auto (CUDA when present), cpu, cuda, cuda:N."),
    precision: str = typer.Option("auto", "--precision", help="auto (bf16 on CPUs with native bf16, + channels_last for ResNet50; fp32 elsewhere), fp32, bf16."),
    score_thresh: Optional[float] = typer.Option(None, "--score-thresh", help="Drop detections below this score (default: the model's, 0.05; with --import: keep all)."),
    min_size: Optional[int] = typer.Option(None, "--min-size", help="Model input shorter side (px); default: the checkpoint's."),
    max_size: Optional[int] = typer.Option(None, "--max-size", help="Model input longer-side limit (px)."),
    threads: Optional[int] = typer.Option(None, "--threads", help="CPU threads for torch (default: all cores; 1 is faster on a busy shared machine)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace detections of this name made with other weights/settings."),
) -> None:
    """Run a detector over every frame of a dataset, or import another detector's predictions; results are cached (rerunning is free, interrupted runs resume)."""
    if import_file is not None or export_file is not None:
        _import_or_export(dataset, import_file, export_file, weights, detector, classes, class_names, ids_from, rest,
                          drop_other_classes, box_masks, skip_unknown_images, score_thresh, overwrite)
        return
    if weights is None:
        raise InputError("pass --weights CKPT (a detector to run), or --import PRED.json --detector NAME")
    from lookaround_cli.detection.cache import run_detection
    from lookaround_cli.detection.config import InferenceConfig
    from lookaround_cli.detection.inference import Detector
    from lookaround_cli.io.dataset import Dataset

    ds = Dataset(dataset)
    name = detector or (Path(weights).stem if weights.upper() != "DEFAULT" else f"coco-{arch or 'maskrcnn_resnet50_fpn'}")
    cfg = InferenceConfig(batch_size=batch_size, device=device, precision=precision, score_thresh=score_thresh, threads=threads)
    overrides = {k: v for k, v in (("min_size", min_size), ("max_size", max_size)) if v is not None}
    task = split_names(classes)
    det = Detector.from_weights(weights, task, arch, split_names(class_names), cfg, overrides)
    missing = det.info.class_map.missing_task_classes()
    if missing:
        console.print(f"[yellow]warning:[/] the detector has no class for {', '.join(missing)}: never predicted")
    console.print(f"detector {det.info.model_config.arch} from {det.info.source} (sha256 {det.info.sha256[:12]}), "
                  f"{det.device}, {'bf16' if det.bf16 else 'fp32'}{' channels_last' if det.channels_last else ''}")
    on_interrupt(f"the detections done so far are kept in {ds.root / 'detections' / name}; "
                 "rerun the same command to resume from there")
    with rate_progress(f"detect {name}", "frames") as update:
        cache = run_detection(ds, name, det, overwrite=overwrite, progress=lambda d, t: update(d, t))
    n_det = sum(len(b[1]) for b in cache.iter_boxes())
    t = cache.meta.get("timing", {})
    rate = " (cached: nothing to do)" if cache.frames_run == 0 else f", {t['frames_per_s']:.2f} frames/s" if t.get("frames_per_s") else ""
    if cache.frames_resumed and cache.frames_run:
        rate += f" (resumed an interrupted run: {cache.frames_resumed} frames were already done)"
    console.print(f"{cache.root}: {len(cache)} frames, {n_det} detections{rate}")


def _import_or_export(dataset: Path, import_file: Optional[Path], export_file: Optional[Path], weights: Optional[str],
                      detector: Optional[str], classes: Optional[str], class_names: Optional[str], ids_from: Optional[Path],
                      rest: str, drop_other_classes: bool, box_masks: bool, skip_unknown_images: bool, score_thresh: Optional[float],
                      overwrite: bool) -> None:
    """``detect --import`` / ``detect --export``."""
    from lookaround_cli.io.dataset import Dataset

    if import_file is not None and export_file is not None:
        raise InputError("--import and --export: give one of them")
    if weights is not None:
        raise InputError(f"--{'import' if import_file else 'export'} works without a detector: leave out --weights")
    if not detector:
        raise InputError(f"--{'import' if import_file else 'export'} needs --detector NAME (the detections under DATASET/detections/)")
    ds = Dataset(dataset)
    if export_file is not None:
        from lookaround_cli.detection.export_results import export_results

        n = export_results(ds, detector, export_file, min_score=score_thresh or 0.0, overwrite=overwrite)
        console.print(f"wrote {export_file}: {n} detections of {detector!r} as COCO results")
        return
    from lookaround_cli.detection.import_results import ImportConfig, import_predictions

    assert import_file is not None
    cfg = ImportConfig(classes=split_names(classes), class_names=split_names(class_names),
                       ids_from=str(ids_from) if ids_from else None, rest=rest, min_score=score_thresh or 0.0,
                       drop_other_classes=drop_other_classes, box_masks=box_masks, skip_unknown_images=skip_unknown_images)
    with rate_progress(f"import {detector}", "frames") as update:
        cache, report = import_predictions(ds, import_file, detector, cfg, overwrite=overwrite, progress=lambda d, t: update(d, t))
    for note in report.notes:
        console.print(f"[yellow]note:[/] {note}")
    cached = " (cached: nothing to do)" if cache.frames_run == 0 else ""
    console.print(f"{cache.root}: {len(cache)} frames, {report.imported} of {report.read} detections imported "
                  f"({report.frames_with_detections} frames with detections), classes {', '.join(cache.class_names)}{cached}")
