"""``lookaround finetune``: train a detector on COCO labels (argument handling only).

Multi-GPU: the same command under ``torchrun --nproc_per_node=N -m lookaround_cli finetune ...``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer

from lookaround_cli.cli.app import app, on_interrupt
from lookaround_cli.cli.detect_cmd import rate_progress, split_names
from lookaround_cli.cli.progress import console
from lookaround_cli.errors import InputError


def _check_out(out: Path, overwrite: bool, sources: list, files: list[Any]) -> None:
    """Refuse an --out that is or holds an input, or a folder other than a finetune run (before any work)."""
    from lookaround_cli.io.output_dir import prepare_output_dir

    inputs: list[Any] = [f for f in files if f is not None and Path(f).exists()]
    inside_ok = []
    for s in sources:
        root = Path(s.dataset)
        inputs += [s.labels, *(root / n for n in ("dataset.json", "frames.jsonl", "rgb", "depth", "annotations", "detections", "labels"))]
        inputs.append(root)
        inside_ok.append(root)
    # Its own runs are left to the engine, which knows --resume from --overwrite.
    prepare_output_dir(out, overwrite, ("finetune",), inputs=inputs, inside_ok=inside_ok, replace_own=True)


@app.command(no_args_is_help=True)
def finetune(
    sources: list[str] = typer.Argument(..., help="Training data: DATASET (its annotations/ground_truth.json) or DATASET:LABELS.json (e.g. pseudo-labels; relative to DATASET)."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder (checkpoints, metrics, loss curve; model.pt is the result)."),
    weights: Optional[str] = typer.Option(None, "--weights", "-w", help="Detector to start from (checkpoint or DEFAULT); omit with --arch to train from scratch."),
    arch: Optional[str] = typer.Option(None, "--arch", help="Architecture: for training from scratch, or of a plain state_dict (r50, r50v2, compact)."),
    val: Optional[list[str]] = typer.Option(None, "--val", help="Validation labels DATASET[:LABELS] for --select best-val (never the test set). Repeatable."),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML/JSON file (a \\[finetune] table) with TrainConfig keys: lr, epochs, soft_alpha, triplet_margin, use_triplet, brightness, ...; flags override it."),
    classes: Optional[str] = typer.Option(None, "--classes", help="Task classes: names, comma-separated, or a file (one per line, JSON, COCO categories, YOLO data YAML); default: the training labels' classes."),
    epochs: Optional[int] = typer.Option(None, "--epochs", help="Epochs (paper: 10)."),
    batch_size: Optional[int] = typer.Option(None, "--batch-size", help="Images per optimiser step (paper: 16; gradient accumulation)."),
    micro_batch: Optional[int] = typer.Option(None, "--micro-batch", help="Images per forward pass (default 4)."),
    optimizer: Optional[str] = typer.Option(None, "--optimizer", help="sgd (paper) or adamw (faster from scratch)."),
    lr: Optional[float] = typer.Option(None, "--lr", help="Learning rate (paper, SGD: 1e-4)."),
    momentum: Optional[float] = typer.Option(None, "--momentum", help="SGD momentum (paper: 0.9)."),
    weight_decay: Optional[float] = typer.Option(None, "--weight-decay", help="Weight decay (paper: 1e-5)."),
    schedule: Optional[str] = typer.Option(None, "--schedule", help="constant (paper) or cosine."),
    warmup_steps: Optional[int] = typer.Option(None, "--warmup-steps", help="Linear warm-up steps (default 0)."),
    grad_clip: Optional[float] = typer.Option(None, "--grad-clip", help="Max gradient norm."),
    no_soft: bool = typer.Option(False, "--no-soft", help="Hard labels only (no soft-target term)."),
    no_triplet: bool = typer.Option(False, "--no-triplet", help="No triplet loss."),
    alpha: Optional[float] = typer.Option(None, "--alpha", help="Soft-target weight alpha (paper: 0.7)."),
    margin: Optional[float] = typer.Option(None, "--margin", help="Triplet margin (paper: 0.3)."),
    triplet_weight: Optional[float] = typer.Option(None, "--triplet-weight", help="Weight of the triplet term (1.0)."),
    ignore_iof: Optional[float] = typer.Option(None, "--ignore-iof", min=0.0, max=1.0,
                                               help="Background anchors/proposals this much inside a crowd (ignore) box are left out of the losses (0.5).", show_default=False),
    no_ignore: bool = typer.Option(False, "--no-ignore-regions", help="Train crowd (ignore) boxes as background, like the paper's recipe."),
    distill: Optional[float] = typer.Option(None, "--distill", min=0.0,
                                            help="Weight of the KL term keeping background proposals close to the starting detector (default 0 = off, the paper's recipe; Table I: 1.0).", show_default=False),
    no_augment: bool = typer.Option(False, "--no-augment", help="No colour jitter / flips."),
    no_group_views: bool = typer.Option(False, "--no-group-views", help="Plain shuffled batches (no multi-view grouping)."),
    skip_unlabelled: bool = typer.Option(False, "--skip-unlabelled", help="Leave out images without labels (for pseudo-labels: there they are mostly missed objects)."),
    train_bn: bool = typer.Option(False, "--train-bn", help="Keep a checkpoint's BatchNorm trainable (default: frozen)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Random seed (default 0; runs are deterministic given it)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="DataLoader worker processes (2)."),
    device: Optional[str] = typer.Option(None, "--device", help="auto (default), cpu, cuda."),
    precision: Optional[str] = typer.Option(None, "--precision", help="fp32 (default) or bf16 autocast."),
    threads: Optional[int] = typer.Option(None, "--threads", help="CPU threads for torch (default: all cores; 1 is faster on a busy shared machine)."),
    select: Optional[str] = typer.Option(None, "--select", help="Which checkpoint becomes model.pt: last (default) or best-val."),
    val_max_images: Optional[int] = typer.Option(None, "--val-max-images", help="Validate on at most this many images per --val source."),
    max_steps: Optional[int] = typer.Option(None, "--max-steps", help="Stop after this many optimiser steps."),
    min_size: Optional[int] = typer.Option(None, "--min-size", help="Model input shorter side (px)."),
    max_size: Optional[int] = typer.Option(None, "--max-size", help="Model input longer-side limit (px)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out from its last.pt."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace a run in --out."),
) -> None:
    """Fine-tune a detector on labels: standard Mask R-CNN losses + soft targets + triplet loss (Disagreement Reconciliation).

    Several GPUs: the same arguments under [bold]torchrun --nproc_per_node=N -m lookaround_cli finetune ...[/] (DDP).
    """
    from lookaround_cli.config_file import load_config_file
    from lookaround_cli.config_override import override
    from lookaround_cli.detection.config import default_config
    from lookaround_cli.detection.engine import TrainConfig, train
    from lookaround_cli.detection.train_data import LabelSource
    from lookaround_cli.evaluation.train_validation import HeldOutValidation

    values: dict[str, Any] = load_config_file(config, "finetune")
    flags = {"epochs": epochs, "batch_size": batch_size, "micro_batch": micro_batch, "optimizer": optimizer, "lr": lr, "momentum": momentum,
             "weight_decay": weight_decay, "schedule": schedule, "warmup_steps": warmup_steps, "grad_clip": grad_clip,
             "soft_alpha": alpha, "triplet_margin": margin, "triplet_weight": triplet_weight, "seed": seed,
             "workers": workers, "device": device, "precision": precision, "threads": threads, "select": select,
             "val_max_images": val_max_images, "max_steps": max_steps}
    values.update({k: v for k, v in flags.items() if v is not None})
    if no_soft:
        values["use_soft"] = False
    if no_triplet:
        values["use_triplet"] = False
    if no_augment:
        values["enabled"] = False
    if no_group_views:
        values["group_views"] = False
    if skip_unlabelled:
        values["skip_unlabelled"] = True
    if ignore_iof is not None and no_ignore:
        raise InputError("--ignore-iof and --no-ignore-regions: give one of them")
    if ignore_iof is not None:
        values["ignore_iof"] = ignore_iof if ignore_iof > 0 else None
    if no_ignore:
        values["ignore_iof"] = None
    if distill is not None:
        values["distill_weight"] = distill
    if train_bn:
        values["freeze_bn"] = False
    cfg = override(TrainConfig(), values, str(config) if config else "options")
    task = split_names(classes)
    size: dict[str, Any] = {k: v for k, v in (("min_size", min_size), ("max_size", max_size)) if v is not None}
    model_config = None
    if weights is None and arch is not None:
        model_config = default_config(arch, task or default_config(arch).class_names, frozen_bn=False, **size)
    elif size:
        model_config = default_config(arch or "r50", **size)
    srcs = [LabelSource.parse(s) for s in sources]
    vals = [LabelSource.parse(s) for s in (val or [])]
    _check_out(out, overwrite, srcs + vals, [weights, config])
    validation = HeldOutValidation(vals, cfg.val_max_images) if vals else None

    def interrupted() -> str:
        if (out / "last.pt").is_file():
            return f"{out / 'last.pt'} holds the last finished epoch; rerun with --resume to continue from it"
        return f"no epoch had finished, nothing to resume in {out}; rerun the command to start again"

    on_interrupt(interrupted)

    def on_start(info: dict[str, Any]) -> None:
        d = info["data"]
        console.print(f"training {info['model_config']['arch']} on {info['images']} images ({d['annotations']} labels, "
                      f"{d['instances']} instances, {d['with_class_probs']} soft targets, {d.get('ignore_regions', 0)} ignore regions), {info['steps_per_epoch']} steps/epoch "
                      f"x {cfg.epochs} epochs, accumulation {info['accumulation']}, {info['device']}")
        if info.get("new_classes"):
            console.print(f"[yellow]note:[/] classes new to the starting detector (their head rows start untrained): "
                          f"{', '.join(info['new_classes'])}")
        if d["dropped_category"]:
            console.print(f"[yellow]dropped labels of classes outside the task:[/] {d['dropped_category']}")

    with rate_progress("finetune", "img") as update:
        def on_step(rec: dict[str, Any]) -> None:
            update(rec["step"], rec["total_steps"], epoch=f"{rec['epoch'] + 1}/{rec['epochs']}", loss=float(rec["loss_total"]),
                   **({"img/s": float(rec["images_per_s"])} if rec.get("images_per_s") else {}))

        def on_epoch(rec: dict[str, Any]) -> None:
            v = f", val mAP@50 {100 * rec['val_map50']:.2f}" if rec.get("val_map50") is not None else ""
            console.print(f"epoch {rec['epoch'] + 1}: loss {rec.get('loss_total', float('nan')):.4f}{v}")

        res = train(srcs, out, cfg, init_weights=weights, model_config=model_config, validation=validation,
                    class_names=task, arch=arch if weights is not None else None, resume=resume, overwrite=overwrite,
                    on_step=on_step, on_epoch=on_epoch, on_start=on_start)
    sel = res.selection
    if not sel:  # a non-zero DDP rank: rank 0 reports
        return
    extra = f" (val mAP@50 {100 * sel['val_map50']:.2f})" if sel.get("val_map50") is not None else ""
    console.print(f"{res.model_path}: epoch {(sel.get('epoch') or 0) + 1} by rule '{sel.get('rule')}'{extra}; "
                  f"{res.steps} steps, {res.images_per_s:.2f} images/s")
