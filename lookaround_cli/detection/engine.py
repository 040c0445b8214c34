"""The fine-tuning engine: standard Mask R-CNN losses + Disagreement Reconciliation terms.

Defaults are the paper's: SGD lr 1e-4, momentum 0.9, weight decay 1e-5, 10 epochs, batch 16
(accumulated over micro-batches), colour augmentation, soft-target mixing alpha 0.7, triplet
margin 0.3. The same code trains the supervised / pretraining runs (ground-truth labels: hard
targets, no instance ids), the SEAL and self-training baselines (``use_soft=False``,
``use_triplet=False``) and the full method.

Outputs in ``OUT/``::

    last.pt        full training state after the last finished epoch (for --resume)
    best.pt        full state of the best epoch (select="best-val" only)
    model.pt       the selected detector, model only (what detect/eval/label use)
    config.json    resolved configuration, data report, the selection rule and its outcome
    metrics.jsonl / metrics.csv   one record per optimiser step, every loss term
    epochs.jsonl   one record per epoch (mean losses, validation mAP@50)
    loss_curve.png

The selection rule is explicit: ``last`` (default, the paper's protocol: the model after the last
epoch) or ``best-val`` (highest mAP@50 on the ``--val`` labels, which must not be the test set:
the engine never sees test data).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from torch import nn

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.config_file import to_jsonable
from lookaround_cli.detection.checkpoint import (
    build_from_weights, load_model_weights, load_weights, model_payload, read_checkpoint, save_checkpoint,
)
from lookaround_cli.detection.config import LossConfig, ModelConfig
from lookaround_cli.detection.distributed import DistInfo, all_reduce_mean, barrier, init_distributed
from lookaround_cli.detection.inference import forward_images, resolve_device
from lookaround_cli.detection.distill import Teacher
from lookaround_cli.detection.models import build_detector
from lookaround_cli.detection.sampler import InstanceGroupBatchSampler
from lookaround_cli.detection.train_data import AugmentConfig, LabelledFrames, LabelSource, collate
from lookaround_cli.detection.train_log import MetricsLog
from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.io.atomic import write_json_atomic
from lookaround_cli.io.dataset import read_rgb

SELECT_RULES = ("last", "best-val")
#: Settings that may differ on --resume (they do not change the result).
RESUME_FREE = {"epochs", "workers", "threads", "device", "max_steps"}


@dataclass(frozen=True)
class TrainConfig:
    """Fine-tuning settings (paper defaults).

    Attributes:
        epochs: passes over the labels (paper: 10).
        batch_size: images per optimiser step (paper: 16), reached by gradient accumulation.
        micro_batch: images per forward pass (and per sampler group); ``batch_size`` is rounded up
            to a multiple of ``micro_batch * world_size``.
        optimizer: ``sgd`` (paper) or ``adamw`` (our choice for pretraining from scratch, where
            it converges in far fewer steps; ``momentum`` is then unused).
        lr / momentum / weight_decay: SGD (paper: 1e-4 / 0.9 / 1e-5).
        schedule: ``constant`` (paper) or ``cosine`` (decay to 0 over all steps).
        warmup_steps: linear warm-up steps (0 = none).
        grad_clip: max gradient norm (None = no clipping).
        losses: soft-target and triplet settings.
        augment: colour jitter / flips.
        group_views: batch sampler groups views of shared instances (False: plain shuffling).
        freeze_bn: when starting from a checkpoint, freeze its BatchNorm layers (small batches).
        seed: everything random derives from it (sampler, augmentation, proposal sampling).
        workers: DataLoader worker processes.
        device: ``auto`` / ``cpu`` / ``cuda``.
        precision: ``fp32`` or ``bf16`` (autocast).
        threads: torch CPU threads (None: torch default).
        select: ``last`` or ``best-val`` (see the module docstring).
        val_max_images: validate on at most this many images per validation source.
        max_steps: stop after this many optimiser steps (smoke tests, benchmarks).
        skip_unlabelled: leave out the images that have no label (our option, default off; the
            torchvision detection reference drops them too). With pseudo-labels an image without
            a label is mostly a view whose objects the labeller missed, and training on it teaches
            the detector to see nothing there. With true labels it is a real negative, so keep it.
    """

    epochs: int = 10
    batch_size: int = 16
    micro_batch: int = 4
    optimizer: str = "sgd"
    lr: float = 1e-4
    momentum: float = 0.9
    weight_decay: float = 1e-5
    schedule: str = "constant"
    warmup_steps: int = 0
    grad_clip: float | None = None
    losses: LossConfig = LossConfig()
    augment: AugmentConfig = AugmentConfig()
    group_views: bool = True
    freeze_bn: bool = True
    seed: int = 0
    workers: int = 2
    device: str = "auto"
    precision: str = "fp32"
    threads: int | None = None
    select: str = "last"
    val_max_images: int | None = None
    max_steps: int | None = None
    skip_unlabelled: bool = False

    def validate(self) -> None:
        if self.epochs < 1 or self.batch_size < 1 or self.micro_batch < 1:
            raise InputError("epochs, batch_size and micro_batch must be >= 1")
        if self.lr <= 0:
            raise InputError(f"lr must be > 0, got {self.lr}")
        if self.optimizer not in ("sgd", "adamw"):
            raise InputError(f"optimizer must be sgd or adamw, got {self.optimizer!r}")
        if self.schedule not in ("constant", "cosine"):
            raise InputError(f"schedule must be constant or cosine, got {self.schedule!r}")
        if self.select not in SELECT_RULES:
            raise InputError(f"select must be one of {SELECT_RULES}, got {self.select!r}")
        if self.precision not in ("fp32", "bf16"):
            raise InputError(f"precision must be fp32 or bf16, got {self.precision!r}")
        self.losses.validate()

    def with_flat(self, values: dict[str, Any], where: str = "config") -> "TrainConfig":
        """A copy with ``values`` set; keys may name TrainConfig, LossConfig or AugmentConfig fields."""
        own = {f.name for f in dataclasses.fields(self)}
        lossk = {f.name for f in dataclasses.fields(LossConfig)}
        augk = {f.name for f in dataclasses.fields(AugmentConfig)}
        top, lo, au = {}, {}, {}
        for k, v in values.items():
            k = k.replace("-", "_")
            if k in own and k not in ("losses", "augment"):
                top[k] = v
            elif k in lossk:
                lo[k] = v
            elif k in augk:
                au[k] = v
            else:
                raise InputError(f"{where}: unknown option {k!r}")
        return dataclasses.replace(self, losses=dataclasses.replace(self.losses, **lo),
                                   augment=dataclasses.replace(self.augment, **au), **top)


@dataclass
class TrainResult:
    """What a run produced.

    Attributes:
        out_dir: the output folder; model_path: the selected detector (``model.pt``).
        epochs_done: finished epochs; steps: optimiser steps; images_per_s: training throughput.
        selection: the rule, the chosen epoch and its validation metric (if any).
        history: per-epoch records.
        data: the label report (counts, dropped annotations).
    """

    out_dir: Path
    model_path: Path
    epochs_done: int
    steps: int
    images_per_s: float
    selection: dict[str, Any]
    history: list[dict[str, Any]] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)


def _seed_all(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % (2 ** 32))
    torch.manual_seed(seed)


def _step_seed(seed: int, epoch: int, micro: int, rank: int) -> int:
    return (seed * 1_000_003 + epoch * 10_007 + micro * 101 + rank) % (2 ** 31 - 1)


def _lr_lambda(cfg: TrainConfig, total_steps: int) -> Callable[[int], float]:
    def f(step: int) -> float:
        w = 1.0
        if cfg.warmup_steps > 0 and step < cfg.warmup_steps:
            w = (step + 1) / cfg.warmup_steps
        if cfg.schedule == "cosine":
            t = min(1.0, step / max(1, total_steps))
            w *= 0.5 * (1.0 + math.cos(math.pi * t))
        return w
    return f


def _unwrap(model: nn.Module) -> nn.Module:
    return model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model


def _comparable(config_json: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in config_json.items() if k not in RESUME_FREE}


@dataclass
class _ValSet:
    source: LabelSource
    gt: dict
    images: list[tuple[int, Path]]


def _load_val(sources: list[LabelSource], max_images: int | None) -> list[_ValSet]:
    out = []
    for src in sources:
        lp = src.labels_path()
        if not lp.is_file():
            raise InputError(f"{lp}: validation labels not found")
        gt = json.loads(lp.read_text())
        ims = [(int(im["id"]), Path(src.dataset) / im["file_name"]) for im in gt.get("images", [])]
        if max_images is not None and len(ims) > max_images:
            step = len(ims) / max_images
            ims = [ims[int(i * step)] for i in range(max_images)]
            keep = {i for i, _ in ims}
            gt = {**gt, "images": [im for im in gt["images"] if int(im["id"]) in keep],
                  "annotations": [a for a in gt.get("annotations", []) if int(a["image_id"]) in keep]}
        out.append(_ValSet(src, gt, ims))
    return out


def validate(model: nn.Module, val_sets: list[_ValSet], class_names: tuple[str, ...], device: torch.device,
             bf16: bool, batch: int) -> dict[str, Any]:
    """mAP@50 of ``model`` on each validation set, and their mean."""
    from lookaround_cli.evaluation.coco_eval import evaluate_boxes
    from lookaround_cli.evaluation.predictions import detections_to_results

    was_training = model.training
    model.eval()
    per = []
    try:
        for vs in val_sets:
            dets = []
            for b in range(0, len(vs.images), batch):
                chunk = vs.images[b:b + batch]
                outs = forward_images(model, [read_rgb(p) for _, p in chunk], device, bf16)
                for (img_id, _), o in zip(chunk, outs):
                    dets.append((img_id, o["boxes"].cpu().numpy(), o["scores"].cpu().numpy(), o["labels"].cpu().numpy()))
            res = evaluate_boxes(vs.gt, detections_to_results(dets, class_names, vs.gt))
            per.append({"labels": str(vs.source.labels_path()), "map50": res.map50, "map": res.map})
    finally:
        model.train(was_training)
    return {"map50": float(np.mean([p["map50"] for p in per])) if per else None, "per_source": per}


def _make_model(init_weights: str | Path | None, model_config: ModelConfig | None, class_names: tuple[str, ...] | None,
                config: TrainConfig, arch: str | None) -> tuple[nn.Module, ModelConfig, dict[str, Any]]:
    if init_weights is None:
        if model_config is None:
            raise InputError("finetune: pass --weights (a detector to start from) or --arch to train from scratch")
        cfg = model_config if class_names is None else model_config.replace(class_names=tuple(class_names))
        torch.manual_seed(config.seed)
        return build_detector(cfg, config.losses), cfg, {"weights": None}
    loaded = load_weights(init_weights, arch)
    src_names = loaded.model_config.class_names
    if class_names is None:
        class_names = DEFAULT_TASK_CLASSES if len(src_names) >= 80 else src_names
    from lookaround_cli.detection.class_map import ClassMap

    new_classes = ClassMap.from_names(src_names, tuple(class_names), require_match=False).missing_task_classes()
    overrides = {"frozen_bn": True} if config.freeze_bn else {}
    if model_config is not None:
        overrides.update({k: v for k, v in model_config.to_dict().items()
                          if k in ("min_size", "max_size") and v != getattr(loaded.model_config, k)})
    torch.manual_seed(config.seed)
    model = build_from_weights(loaded, config.losses, tuple(class_names), overrides)
    return model, cast(ModelConfig, model.model_config), {"weights": str(init_weights), "sha256": loaded.sha256, "source_classes": list(src_names),
                                       "new_classes": new_classes}


def labels_class_names(sources: list[LabelSource]) -> tuple[str, ...] | None:
    """The class list the training labels share (category names in id order), or None when the
    files disagree or look like a full COCO label space (80 or more categories).

    So a detector fine-tuned on labels made for the user's classes learns those classes, whatever
    classes it started with.
    """
    from lookaround_cli.io import coco as coco_io

    names: tuple[str, ...] | None = None
    for s in sources:
        coco = coco_io.load_coco(s.labels_path())
        these = tuple(str(c["name"]) for c in sorted(coco.get("categories", []), key=lambda c: int(c["id"])))
        if not these or len(these) >= 80 or (names is not None and these != names):
            return None
        names = these
    return names


def _teacher(model: nn.Module, resumed: bool, init_meta: dict[str, Any], cfg: ModelConfig, config: TrainConfig,
             arch: str | None) -> Teacher | None:
    """The frozen starting detector for ``distill_weight`` > 0 (None otherwise)."""
    if config.losses.distill_weight <= 0:
        return None
    weights = init_meta.get("weights")
    if weights is None:
        raise InputError("distill_weight > 0 keeps the starting detector's view of the background: "
                         "it needs --weights (a detector to fine-tune), not training from scratch")
    if not resumed:
        return Teacher(model)
    if not Path(weights).is_file() and weights != "DEFAULT":
        raise InputError(f"--resume with distill_weight > 0: the starting weights {weights} are gone; "
                         "put them back or start again with --overwrite")
    start, _, _ = _make_model(weights, None, cfg.class_names, config, arch)
    return Teacher(start)


def train(sources: list[LabelSource], out_dir: Path | str, config: TrainConfig = TrainConfig(),
          init_weights: str | Path | None = None, model_config: ModelConfig | None = None,
          val_sources: list[LabelSource] | None = None, class_names: tuple[str, ...] | None = None,
          arch: str | None = None, resume: bool = False, overwrite: bool = False,
          on_step: Callable[[dict[str, Any]], None] | None = None,
          on_epoch: Callable[[dict[str, Any]], None] | None = None,
          on_start: Callable[[dict[str, Any]], None] | None = None) -> TrainResult:
    """Fine-tune (or train from scratch) a detector on COCO labels.

    Args:
        sources: training datasets and their labels.
        out_dir: output folder (see the module docstring).
        config: training settings.
        init_weights: checkpoint to start from (or ``DEFAULT``); None trains ``model_config`` from scratch.
        model_config: architecture for training from scratch (or ``min_size``/``max_size`` overrides).
        val_sources: validation labels for ``select="best-val"`` (never the test set).
        class_names: the task classes (default: the paper's six for a COCO checkpoint, else the
            checkpoint's own classes).
        arch: architecture of a plain state-dict checkpoint.
        resume: continue from ``OUT/last.pt``.
        overwrite: replace an existing run in ``out_dir``.
        on_step / on_epoch / on_start: callbacks (rank 0 only) for progress display.

    Raises:
        InputError: bad inputs; OutputExistsError: ``out_dir`` has a run and neither resume nor overwrite.
    """
    config.validate()
    info: DistInfo = init_distributed()
    out = Path(out_dir)
    last_path, best_path, model_path = out / "last.pt", out / "best.pt", out / "model.pt"
    if config.select == "best-val" and not val_sources:
        raise InputError("--select best-val needs --val DATASET[:LABELS] (held-out labels, never the test set)")
    if last_path.exists() and not resume and not overwrite:
        raise OutputExistsError(f"{out}: a training run exists; pass --resume to continue it or --overwrite to start again")
    if resume and not last_path.exists():
        raise InputError(f"{out}: nothing to resume (no last.pt)")
    if config.threads:
        torch.set_num_threads(int(config.threads))
    device = resolve_device(config.device)
    if info.enabled and device.type == "cuda":
        device = torch.device("cuda", info.local_rank)
    _seed_all(config.seed)

    state: dict[str, Any] | None = read_checkpoint(last_path) if resume else None
    if state is not None:
        cfg = ModelConfig.from_dict(state["model_config"])
        model = build_detector(cfg, config.losses)
        load_model_weights(model, state["model"], str(last_path))
        init_meta = state.get("init", {})
    else:
        if class_names is None and init_weights is not None:
            class_names = labels_class_names(sources)
        model, cfg, init_meta = _make_model(init_weights, model_config, class_names, config, arch)
    teacher = _teacher(model, state is not None, init_meta, cfg, config, arch)
    config_json = {**to_jsonable(config), "sources": [to_jsonable(dataclasses.asdict(s)) for s in sources],
                   "val_sources": [to_jsonable(dataclasses.asdict(s)) for s in (val_sources or [])], "init": init_meta,
                   "world_size": info.world_size}
    if state is not None:
        old = state.get("config", {})
        diff = sorted(k for k in set(_comparable(old)) | set(_comparable(config_json))
                      if _comparable(old).get(k) != _comparable(config_json).get(k) and k != "init")
        if diff:
            raise InputError(f"--resume: {out} was trained with other settings ({', '.join(diff)}); use another --out")

    data = LabelledFrames(sources, cfg.class_names, config.augment, config.seed, skip_unlabelled=config.skip_unlabelled)
    val_sets = _load_val(val_sources, config.val_max_images) if val_sources else []
    sampler = InstanceGroupBatchSampler(data.instances(), config.micro_batch, config.seed, info.rank,
                                        info.world_size, config.group_views)
    loader = torch.utils.data.DataLoader(data, batch_sampler=sampler, num_workers=config.workers, collate_fn=collate,
                                         persistent_workers=False)
    accum = max(1, math.ceil(config.batch_size / (config.micro_batch * info.world_size)))
    steps_per_epoch = math.ceil(len(sampler) / accum)
    total_steps = steps_per_epoch * config.epochs
    if config.max_steps is not None:
        total_steps = min(total_steps, int(config.max_steps))

    model.to(device).train()
    if teacher is not None:
        teacher.to(device).attach(model)
    if not config.losses.use_triplet and getattr(model.roi_heads, "embed_head", None) is not None:
        model.roi_heads.embed_head.requires_grad_(False)  # unused: keep it out of the optimiser and of DDP
    params = [p for p in model.parameters() if p.requires_grad]
    if config.optimizer == "adamw":
        opt: torch.optim.Optimizer = torch.optim.AdamW(params, lr=config.lr, weight_decay=config.weight_decay)
    else:
        opt = torch.optim.SGD(params, lr=config.lr, momentum=config.momentum, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, _lr_lambda(config, steps_per_epoch * config.epochs))
    start_epoch, step = 0, 0
    best: dict[str, Any] = {"rule": config.select, "epoch": None, "val_map50": None}
    history: list[dict[str, Any]] = []
    if state is not None:
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        start_epoch, step = int(state["epoch"]), int(state["step"])
        best = dict(state.get("best", best))
        history = list(state.get("history", []))
    net: nn.Module = model
    if info.enabled:
        net = nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None,
                                                  find_unused_parameters=False)
    log = MetricsLog(out, enabled=info.is_main, resume_epoch=start_epoch if state is not None else None)
    if info.is_main:
        out.mkdir(parents=True, exist_ok=True)
        if state is None:  # a fresh run (or --overwrite): no checkpoint of an earlier run may stay beside it
            for stale in (last_path, best_path, model_path, out / "loss_curve.png"):
                stale.unlink(missing_ok=True)
        write_json_atomic(out / "config.json", {"train": config_json, "model_config": cfg.to_dict(),
                                                "data": data.report.to_dict(), "selection_rule": config.select,
                                                "accumulation": accum, "steps_per_epoch": steps_per_epoch})
    if on_start and info.is_main:
        on_start({"images": len(data), "steps_per_epoch": steps_per_epoch, "total_steps": total_steps,
                  "new_classes": list(init_meta.get("new_classes", [])),
                  "accumulation": accum, "start_epoch": start_epoch, "step": step, "data": data.report.to_dict(),
                  "device": str(device), "model_config": cfg.to_dict()})
    autocast = (lambda: torch.autocast(device.type, dtype=torch.bfloat16)) if config.precision == "bf16" else contextlib.nullcontext
    roi: Any = _unwrap(net).roi_heads  # the project's RoIHeads (roi_heads.py), with last_terms
    t_run, imgs_run = 0.0, 0
    stopped = False
    epochs_done = start_epoch
    for epoch in range(start_epoch, config.epochs):
        if stopped:
            break
        data.set_epoch(epoch)
        sampler.set_epoch(epoch)
        net.train()
        opt.zero_grad(set_to_none=True)
        n_micro = len(sampler)
        sums: dict[str, float] = {}
        n_steps_epoch = 0
        group: dict[str, float] = {}
        group_imgs, group_n = 0, 0
        t_group = time.perf_counter()
        for mi, (images, targets) in enumerate(loader):
            torch.manual_seed(_step_seed(config.seed, epoch, mi, info.rank))
            images = [im.to(device, non_blocking=True) for im in images]
            targets = [{k: v.to(device) for k, v in t.items() if k != "image_index"} for t in targets]
            group_start = (mi // accum) * accum
            in_group = min(accum, n_micro - group_start)
            last_of_group = (mi + 1 - group_start) == in_group
            sync = contextlib.nullcontext() if (last_of_group or not info.enabled) else cast(nn.parallel.DistributedDataParallel, net).no_sync()
            with sync:
                with autocast():
                    losses = net(images, targets)
                total = sum(losses.values())
                if not torch.isfinite(total):
                    bad = {k: float(v) for k, v in losses.items()}
                    raise InputError(f"training diverged at epoch {epoch + 1}, step {step + 1}: losses {bad}; lower --lr")
                (total / in_group).backward()
            for k, v in losses.items():
                group[k] = group.get(k, 0.0) + float(v.detach())
            for k, v in roi.last_terms.items():
                group[k] = group.get(k, 0.0) + float(v)
            group["loss_total"] = group.get("loss_total", 0.0) + float(total.detach())
            group_imgs += len(images)
            group_n += 1
            if not last_of_group:
                continue
            if config.grad_clip:
                torch.nn.utils.clip_grad_norm_(params, config.grad_clip)
            opt.step()
            sched.step()
            opt.zero_grad(set_to_none=True)
            step += 1
            n_steps_epoch += 1
            dt = time.perf_counter() - t_group
            t_run += dt
            imgs_run += group_imgs * info.world_size
            rec: dict[str, Any] = {"epoch": epoch, "step": step, "lr": opt.param_groups[0]["lr"],
                                   "images": group_imgs * info.world_size, "seconds": round(dt, 4),
                                   "images_per_s": round(group_imgs * info.world_size / dt, 3) if dt > 0 else None}
            for k, v in group.items():
                rec[k] = all_reduce_mean(v / group_n, info, device)
                sums[k] = sums.get(k, 0.0) + rec[k]
            log.step(rec)
            if on_step and info.is_main:
                on_step({**rec, "total_steps": total_steps, "epochs": config.epochs})
            group, group_imgs, group_n = {}, 0, 0
            t_group = time.perf_counter()
            if config.max_steps is not None and step >= config.max_steps:
                stopped = True
                break
        epoch_rec: dict[str, Any] = {"epoch": epoch, "steps": n_steps_epoch,
                                     **{k: v / max(1, n_steps_epoch) for k, v in sums.items()}}
        if val_sets and info.is_main:
            v = validate(_unwrap(net), val_sets, cfg.class_names, device, config.precision == "bf16", config.micro_batch)
            epoch_rec["val_map50"] = v["map50"]
            epoch_rec["val"] = v["per_source"]
        barrier(info)
        history.append(epoch_rec)
        finished = epoch + 1 if not stopped or n_steps_epoch == steps_per_epoch else epoch
        epochs_done = finished
        improved = (config.select == "best-val" and epoch_rec.get("val_map50") is not None
                    and (best["val_map50"] is None or epoch_rec["val_map50"] > best["val_map50"]))
        if improved:
            best = {"rule": config.select, "epoch": epoch, "val_map50": epoch_rec["val_map50"]}
        if info.is_main:
            payload = model_payload(_unwrap(net), cfg, optimizer=opt.state_dict(), scheduler=sched.state_dict(),
                                    epoch=finished, step=step, config=config_json, init=init_meta,
                                    best=best if config.select == "best-val" else {"rule": "last", "epoch": epoch},
                                    history=history)
            save_checkpoint(last_path, payload)
            if improved:
                save_checkpoint(best_path, payload)
            log.epoch(epoch_rec)
            log.plot()
        if on_epoch and info.is_main:
            on_epoch(epoch_rec)
        barrier(info)

    if teacher is not None:
        teacher.detach()
    selection: dict[str, Any]
    if info.is_main:
        if config.select == "best-val" and best_path.exists():
            chosen = read_checkpoint(best_path)
            selection = {"rule": "best-val", "epoch": best["epoch"], "val_map50": best["val_map50"]}
        else:
            chosen = read_checkpoint(last_path)
            selection = {"rule": "last", "epoch": int(chosen["epoch"]) - 1}
        export = {"format": chosen["format"], "version": chosen["version"], "model_config": chosen["model_config"],
                  "model": chosen["model"], "training": {"selection": selection, "config": config_json,
                                                         "history": chosen.get("history", []), "data": data.report.to_dict()}}
        save_checkpoint(model_path, export)
        cj = json.loads((out / "config.json").read_text())
        cj["selection"] = selection
        write_json_atomic(out / "config.json", cj)
    else:
        selection = {}
    barrier(info)
    return TrainResult(out, model_path, epochs_done, step,
                       imgs_run / t_run if t_run > 0 else 0.0, selection, history, data.report.to_dict())
