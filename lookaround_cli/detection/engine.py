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

import dataclasses
import json
import math
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, cast

import numpy as np
import torch
from torch import nn

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.config_file import to_jsonable
from lookaround_cli.detection.checkpoint import (
    build_from_weights, load_model_weights, load_weights, model_payload, read_checkpoint, save_checkpoint,
)
from lookaround_cli.detection.config import LossConfig, ModelConfig
from lookaround_cli.detection.distributed import DistInfo, barrier, init_distributed
from lookaround_cli.detection.inference import resolve_device
from lookaround_cli.detection.distill import Teacher
from lookaround_cli.detection.models import build_detector
from lookaround_cli.detection.sampler import InstanceGroupBatchSampler
from lookaround_cli.detection.train_data import AugmentConfig, LabelledFrames, LabelSource, collate
from lookaround_cli.detection.train_log import CallbackList, MetricsLog, ProgressHooks, TrainCallback
from lookaround_cli.detection.train_loop import (
    StepSettings, Validation, evaluate, select_checkpoint, train_one_epoch, update_best,
)
from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.io.atomic import write_json_atomic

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
    #: nested configs whose fields a config file or an option may set at the top level
    #: (``soft_alpha`` for ``losses.soft_alpha``, ``brightness`` for ``augment.brightness``)
    OVERRIDE_FLAT: ClassVar[tuple[str, ...]] = ("losses", "augment")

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


def _make_model(init_weights: str | Path | None, model_config: ModelConfig | None, class_names: tuple[str, ...] | None,
                config: TrainConfig, arch: str | None) -> tuple[nn.Module, ModelConfig, dict[str, Any]]:
    if init_weights is None:
        if model_config is None:
            raise InputError("finetune: pass `init_weights` (a detector to start from) or `model_config` to train from scratch")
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
                         "it needs `init_weights` (a detector to fine-tune), not training from scratch")
    if not resumed:
        return Teacher(model)
    if not Path(weights).is_file() and weights != "DEFAULT":
        raise InputError(f"`resume=True` with finetune.distill_weight > 0: the starting weights {weights} are gone; "
                         "put them back or start again with `overwrite=True`")
    start, _, _ = _make_model(weights, None, cfg.class_names, config, arch)
    return Teacher(start)


@dataclass(frozen=True)
class _RunFiles:
    """The checkpoints of a run in ``out`` (see the module docstring)."""

    out: Path

    @property
    def last(self) -> Path:
        return self.out / "last.pt"

    @property
    def best(self) -> Path:
        return self.out / "best.pt"

    @property
    def model(self) -> Path:
        return self.out / "model.pt"


def _check_run(files: _RunFiles, config: TrainConfig, validation: Validation | None, resume: bool, overwrite: bool) -> None:
    """Refuse a run that cannot select its checkpoint, would replace a run, or has nothing to resume."""
    if config.select == "best-val" and (validation is None or not validation.sources):
        raise InputError("finetune.select best-val needs `validation` (held-out labels, never the test set)")
    if files.last.exists() and not resume and not overwrite:
        raise OutputExistsError(f"{files.out}: a training run exists; pass `resume=True` to continue it or `overwrite=True` to start again")
    if resume and not files.last.exists():
        raise InputError(f"{files.out}: nothing to resume (no last.pt)")


def _train_device(config: TrainConfig, info: DistInfo) -> torch.device:
    """The device this rank trains on (its own GPU under DDP); sets torch's CPU threads."""
    if config.threads:
        torch.set_num_threads(int(config.threads))
    device = resolve_device(config.device)
    if info.enabled and device.type == "cuda":
        device = torch.device("cuda", info.local_rank)
    return device


def _initial_model(sources: list[LabelSource], config: TrainConfig, state: dict[str, Any] | None, last_path: Path,
                   init_weights: str | Path | None, model_config: ModelConfig | None, class_names: tuple[str, ...] | None,
                   arch: str | None) -> tuple[nn.Module, ModelConfig, dict[str, Any]]:
    """The model to train, its config and where it came from: the resumed run's, or a new one."""
    if state is not None:
        cfg = ModelConfig.from_dict(state["model_config"])
        model = build_detector(cfg, config.losses)
        load_model_weights(model, state["model"], str(last_path))
        return model, cfg, state.get("init", {})
    if class_names is None and init_weights is not None:
        class_names = labels_class_names(sources)
    return _make_model(init_weights, model_config, class_names, config, arch)


def _config_json(config: TrainConfig, sources: list[LabelSource], validation: Validation | None,
                 init_meta: dict[str, Any], info: DistInfo) -> dict[str, Any]:
    """The run's settings as ``config.json`` (``train``) and every checkpoint record them."""
    val_sources = list(validation.sources) if validation is not None else []
    return {**to_jsonable(config), "sources": [to_jsonable(dataclasses.asdict(s)) for s in sources],
            "val_sources": [to_jsonable(dataclasses.asdict(s)) for s in val_sources], "init": init_meta,
            "world_size": info.world_size}


def _check_resumable(state: dict[str, Any], config_json: dict[str, Any], out: Path) -> None:
    """Refuse to resume a run with settings that change the result."""
    old, new = _comparable(state.get("config", {})), _comparable(config_json)
    diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k) and k != "init")
    if diff:
        raise InputError(f"`resume=True`: {out} was trained with other settings ({', '.join(diff)}); use another `out`")


@dataclass
class _Batches:
    """The training data, its sampler and loader, and the step plan."""

    data: LabelledFrames
    sampler: InstanceGroupBatchSampler
    loader: torch.utils.data.DataLoader
    accum: int
    steps_per_epoch: int
    total_steps: int


def _batches(sources: list[LabelSource], cfg: ModelConfig, config: TrainConfig, info: DistInfo) -> _Batches:
    data = LabelledFrames(sources, cfg.class_names, config.augment, config.seed, skip_unlabelled=config.skip_unlabelled)
    sampler = InstanceGroupBatchSampler(data.instances(), config.micro_batch, config.seed, info.rank,
                                        info.world_size, config.group_views)
    loader = torch.utils.data.DataLoader(data, batch_sampler=sampler, num_workers=config.workers, collate_fn=collate,
                                         persistent_workers=False)
    accum = max(1, math.ceil(config.batch_size / (config.micro_batch * info.world_size)))
    steps_per_epoch = math.ceil(len(sampler) / accum)
    total_steps = steps_per_epoch * config.epochs
    if config.max_steps is not None:
        total_steps = min(total_steps, int(config.max_steps))
    return _Batches(data, sampler, loader, accum, steps_per_epoch, total_steps)


def _optimiser(model: nn.Module, config: TrainConfig,
               steps_per_epoch: int) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LambdaLR]:
    """The optimiser over the trainable parameters and its learning-rate schedule."""
    heads: Any = getattr(model, "roi_heads", None)
    if not config.losses.use_triplet and getattr(heads, "embed_head", None) is not None:
        heads.embed_head.requires_grad_(False)  # unused: keep it out of the optimiser and of DDP
    params = [p for p in model.parameters() if p.requires_grad]
    if config.optimizer == "adamw":
        opt: torch.optim.Optimizer = torch.optim.AdamW(params, lr=config.lr, weight_decay=config.weight_decay)
    else:
        opt = torch.optim.SGD(params, lr=config.lr, momentum=config.momentum, weight_decay=config.weight_decay)
    return opt, torch.optim.lr_scheduler.LambdaLR(opt, _lr_lambda(config, steps_per_epoch * config.epochs))


@dataclass
class _Progress:
    """Where the run stands: finished epochs, optimiser steps, the best epoch, per-epoch records."""

    epoch: int
    step: int
    best: dict[str, Any]
    history: list[dict[str, Any]]


def _progress(state: dict[str, Any] | None, opt: torch.optim.Optimizer, sched: torch.optim.lr_scheduler.LambdaLR,
              rule: str) -> _Progress:
    """A fresh run's start, or the resumed run's progress (its optimiser and schedule restored)."""
    best: dict[str, Any] = {"rule": rule, "epoch": None, "val_map50": None}
    if state is None:
        return _Progress(0, 0, best, [])
    opt.load_state_dict(state["optimizer"])
    sched.load_state_dict(state["scheduler"])
    return _Progress(int(state["epoch"]), int(state["step"]), dict(state.get("best", best)), list(state.get("history", [])))


def _ddp(model: nn.Module, info: DistInfo, device: torch.device) -> nn.Module:
    """The model wrapped for DDP (itself in a single process)."""
    if not info.enabled:
        return model
    return nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None,
                                               find_unused_parameters=False)


def _start_outputs(files: _RunFiles, info: DistInfo, resumed_epoch: int | None, doc: dict[str, Any]) -> MetricsLog:
    """The metrics log, and ``config.json``; a fresh run first removes an earlier run's checkpoints."""
    log = MetricsLog(files.out, enabled=info.is_main, resume_epoch=resumed_epoch)
    if info.is_main:
        files.out.mkdir(parents=True, exist_ok=True)
        if resumed_epoch is None:  # a fresh run (or --overwrite): no checkpoint of an earlier run may stay beside it
            for stale in (files.last, files.best, files.model, files.out / "loss_curve.png"):
                stale.unlink(missing_ok=True)
        write_json_atomic(files.out / "config.json", doc)
    return log


def _save_epoch(files: _RunFiles, model: nn.Module, cfg: ModelConfig, opt: torch.optim.Optimizer,
                sched: torch.optim.lr_scheduler.LambdaLR, progress: _Progress, epoch: int, finished: int,
                config_json: dict[str, Any], rule: str, improved: bool) -> None:
    """``last.pt`` after ``epoch`` (``finished`` epochs done), and ``best.pt`` when it is the best."""
    payload = model_payload(model, cfg, optimizer=opt.state_dict(), scheduler=sched.state_dict(),
                            epoch=finished, step=progress.step, config=config_json, init=config_json["init"],
                            best=progress.best if rule == "best-val" else {"rule": "last", "epoch": epoch},
                            history=progress.history)
    save_checkpoint(files.last, payload)
    if improved:
        save_checkpoint(files.best, payload)


def _export(files: _RunFiles, rule: str, best: dict[str, Any], config_json: dict[str, Any],
            data_report: dict[str, Any]) -> dict[str, Any]:
    """Write the selected checkpoint as ``model.pt`` (model only) and its selection into ``config.json``."""
    chosen, selection = select_checkpoint(files.last, files.best, rule, best)
    export = {"format": chosen["format"], "version": chosen["version"], "model_config": chosen["model_config"],
              "model": chosen["model"], "training": {"selection": selection, "config": config_json,
                                                     "history": chosen.get("history", []), "data": data_report}}
    save_checkpoint(files.model, export)
    cj = json.loads((files.out / "config.json").read_text())
    cj["selection"] = selection
    write_json_atomic(files.out / "config.json", cj)
    return selection


def train(sources: list[LabelSource], out_dir: Path | str, config: TrainConfig = TrainConfig(),
          init_weights: str | Path | None = None, model_config: ModelConfig | None = None,
          validation: Validation | None = None, class_names: tuple[str, ...] | None = None,
          arch: str | None = None, resume: bool = False, overwrite: bool = False,
          on_step: Callable[[dict[str, Any]], None] | None = None,
          on_epoch: Callable[[dict[str, Any]], None] | None = None,
          on_start: Callable[[dict[str, Any]], None] | None = None,
          callbacks: Sequence[TrainCallback] = ()) -> TrainResult:
    """Fine-tune (or train from scratch) a detector on COCO labels.

    Args:
        sources: training datasets and their labels.
        out_dir: output folder (see the module docstring).
        config: training settings.
        init_weights: checkpoint to start from (or ``DEFAULT``); None trains ``model_config`` from scratch.
        model_config: architecture for training from scratch (or ``min_size``/``max_size`` overrides).
        validation: scores the model after each epoch (needed by ``select="best-val"``; never on
            the test set), e.g. ``evaluation.train_validation.HeldOutValidation`` (mAP@50 on held-out labels).
        class_names: the task classes (default: the paper's six for a COCO checkpoint, else the
            checkpoint's own classes).
        arch: architecture of a plain state-dict checkpoint.
        resume: continue from ``OUT/last.pt``.
        overwrite: replace an existing run in ``out_dir``.
        on_step / on_epoch / on_start: progress functions (rank 0 only; see :class:`ProgressHooks`).
        callbacks: more rank-0 hooks, called after the metrics log and before the progress functions.

    Raises:
        InputError: bad inputs; OutputExistsError: ``out_dir`` has a run and neither resume nor overwrite.
    """
    config.validate()
    info: DistInfo = init_distributed()
    files = _RunFiles(Path(out_dir))
    _check_run(files, config, validation, resume, overwrite)
    device = _train_device(config, info)
    _seed_all(config.seed)
    state: dict[str, Any] | None = read_checkpoint(files.last) if resume else None
    model, cfg, init_meta = _initial_model(sources, config, state, files.last, init_weights, model_config, class_names, arch)
    teacher = _teacher(model, state is not None, init_meta, cfg, config, arch)
    config_json = _config_json(config, sources, validation, init_meta, info)
    if state is not None:
        _check_resumable(state, config_json, files.out)
    batches = _batches(sources, cfg, config, info)
    model.to(device).train()
    if teacher is not None:
        teacher.to(device).attach(model)
    opt, sched = _optimiser(model, config, batches.steps_per_epoch)
    progress = _progress(state, opt, sched, config.select)
    net = _ddp(model, info, device)
    data_report = batches.data.report.to_dict()
    log = _start_outputs(files, info, progress.epoch if state is not None else None,
                         {"train": config_json, "model_config": cfg.to_dict(), "data": data_report,
                          "selection_rule": config.select, "accumulation": batches.accum,
                          "steps_per_epoch": batches.steps_per_epoch})
    hooks = CallbackList([log, *callbacks, ProgressHooks(on_start, on_step, on_epoch)] if info.is_main else [])
    hooks.on_start({"images": len(batches.data), "steps_per_epoch": batches.steps_per_epoch,
                    "total_steps": batches.total_steps, "epochs": config.epochs,
                    "new_classes": list(init_meta.get("new_classes", [])), "accumulation": batches.accum,
                    "start_epoch": progress.epoch, "step": progress.step, "data": data_report,
                    "device": str(device), "model_config": cfg.to_dict()})
    settings = StepSettings(batches.accum, config.seed, config.max_steps, config.grad_clip, config.precision == "bf16")
    t_run, imgs_run, epochs_done = 0.0, 0, progress.epoch
    for epoch in range(progress.epoch, config.epochs):
        batches.data.set_epoch(epoch)
        batches.sampler.set_epoch(epoch)
        res = train_one_epoch(net, batches.loader, opt, sched, device, epoch, progress.step, settings, info, hooks.on_step)
        progress.step, t_run, imgs_run = res.step, t_run + res.seconds, imgs_run + res.images
        epoch_rec: dict[str, Any] = {"epoch": epoch, "steps": res.steps, **res.losses}
        if validation is not None and info.is_main:
            v = evaluate(_unwrap(net), validation, cfg.class_names, device, settings.bf16, config.micro_batch)
            epoch_rec["val_map50"] = v["map50"]
            epoch_rec["val"] = v["per_source"]
        barrier(info)
        progress.history.append(epoch_rec)
        epochs_done = epoch + 1 if not res.stopped or res.steps == batches.steps_per_epoch else epoch
        progress.best, improved = update_best(progress.best, config.select, epoch, epoch_rec.get("val_map50"))
        if info.is_main:
            _save_epoch(files, _unwrap(net), cfg, opt, sched, progress, epoch, epochs_done, config_json, config.select, improved)
        hooks.on_epoch(epoch_rec)
        barrier(info)
        if res.stopped:
            break
    if teacher is not None:
        teacher.detach()
    selection = _export(files, config.select, progress.best, config_json, data_report) if info.is_main else {}
    barrier(info)
    return TrainResult(files.out, files.model, epochs_done, progress.step,
                       imgs_run / t_run if t_run > 0 else 0.0, selection, history=progress.history, data=data_report)
