"""``lookaround detect``: run a detector over a dataset into its detection cache (argument handling only)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import typer

from lookaround_cli.cli.app import app
from lookaround_cli.cli.progress import console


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
    """``"couch,tv"`` -> ``("couch", "tv")`` (None stays None)."""
    if text is None:
        return None
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    return names or None


@app.command(no_args_is_help=True)
def detect(
    dataset: Path = typer.Argument(..., help="Dataset folder."),
    weights: str = typer.Option(..., "--weights", "-w", help="Detector checkpoint, or DEFAULT for torchvision's COCO weights (needs the network)."),
    detector: Optional[str] = typer.Option(None, "--detector", "-d", help="Name of the detections (DATASET/detections/NAME); default: the checkpoint's file stem."),
    arch: Optional[str] = typer.Option(None, "--arch", help="Architecture of a plain state_dict / DEFAULT: maskrcnn_resnet50_fpn (r50), maskrcnn_resnet50_fpn_v2 (r50v2), maskrcnn_mobilenet_v3_fpn (compact)."),
    classes: Optional[str] = typer.Option(None, "--classes", help="Task classes, comma-separated (default: the paper's six for COCO detectors, else the detector's own)."),
    class_names: Optional[str] = typer.Option(None, "--class-names", help="Class names of a plain non-COCO state_dict, comma-separated, label order."),
    batch_size: int = typer.Option(2, "--batch-size", "-b", min=1, help="Images per forward pass."),
    device: str = typer.Option("auto", "--device", help="auto (CUDA when present), cpu, cuda, cuda:N."),
    precision: str = typer.Option("auto", "--precision", help="auto (bf16 on CPUs with native bf16, + channels_last for ResNet50; fp32 elsewhere), fp32, bf16."),
    score_thresh: Optional[float] = typer.Option(None, "--score-thresh", help="Drop detections below this score (default: the model's, 0.05)."),
    min_size: Optional[int] = typer.Option(None, "--min-size", help="Model input shorter side (px); default: the checkpoint's."),
    max_size: Optional[int] = typer.Option(None, "--max-size", help="Model input longer-side limit (px)."),
    threads: Optional[int] = typer.Option(None, "--threads", help="CPU threads for torch (default: all cores; 1 is faster on a busy shared machine)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace detections of this name made with other weights/settings."),
) -> None:
    """Run a detector over every frame of a dataset; results are cached (rerunning is free, interrupted runs resume)."""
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
    with rate_progress(f"detect {name}", "frames") as update:
        cache = run_detection(ds, name, det, overwrite=overwrite, progress=lambda d, t: update(d, t))
    n_det = sum(len(b[1]) for b in cache.iter_boxes())
    t = cache.meta.get("timing", {})
    rate = " (cached: nothing to do)" if cache.frames_run == 0 else f", {t['frames_per_s']:.2f} frames/s" if t.get("frames_per_s") else ""
    console.print(f"{cache.root}: {len(cache)} frames, {n_det} detections{rate}")
