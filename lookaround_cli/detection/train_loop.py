"""The stages of a fine-tuning run, split as torchvision's detection references split theirs.

- :func:`train_one_epoch`: one pass over the loader, micro-batches accumulated into optimiser
  steps; returns the epoch's mean losses.
- :func:`evaluate`: the caller's :class:`Validation` on an eval-mode model. This package never
  imports the evaluation package: the caller builds the validation (``lookaround finetune --val``:
  ``evaluation.train_validation.HeldOutValidation``) and hands it in.
- :func:`update_best` / :func:`select_checkpoint`: the ``last`` / ``best-val`` selection rule.

:func:`lookaround_cli.detection.engine.train` runs them in order; logging (metrics files, loss
curve, progress) are callbacks (:class:`lookaround_cli.detection.train_log.TrainCallback`).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, cast

import torch
from torch import nn

from lookaround_cli.detection.checkpoint import read_checkpoint
from lookaround_cli.detection.distributed import DistInfo, all_reduce_mean
from lookaround_cli.detection.train_data import LabelSource
from lookaround_cli.errors import InputError


class Validation(Protocol):
    """Scores a detector on held-out labels after each epoch (rank 0 only)."""

    @property
    def sources(self) -> Sequence[LabelSource]:
        """The labels it scores on (recorded in ``config.json``; a resumed run must use the same)."""
        ...

    def __call__(self, model: nn.Module, class_names: Sequence[str], device: torch.device, bf16: bool,
                 batch: int) -> dict[str, Any]:
        """Score ``model`` (already on ``device``, in eval mode, gradients off).

        Args:
            model: the detector being trained.
            class_names: its task classes (label ``i`` is ``class_names[i - 1]``).
            device: where it runs.
            bf16: run inference under bf16 autocast.
            batch: images per forward pass.

        Returns:
            ``{"map50": mean mAP@50 over the sources (a fraction) or None, "per_source": [one
            record per source]}``.
        """
        ...


@dataclass(frozen=True)
class StepSettings:
    """How :func:`train_one_epoch` turns micro-batches into optimiser steps.

    Attributes:
        accum: micro-batches per optimiser step (gradient accumulation; the last step of an
            epoch may have fewer).
        seed: the run's seed; torch is reseeded before every micro-batch from (seed, epoch,
            micro-batch, rank), so a resumed run draws the same proposals as an uninterrupted one.
        max_steps: stop once the run's optimiser step count reaches it (None: the whole epoch).
        grad_clip: max gradient norm (None or 0: no clipping).
        bf16: bf16 autocast of the forward pass.
    """

    accum: int = 1
    seed: int = 0
    max_steps: int | None = None
    grad_clip: float | None = None
    bf16: bool = False


@dataclass
class EpochResult:
    """What one :func:`train_one_epoch` produced.

    Attributes:
        losses: mean of each logged term over the epoch's optimiser steps.
        steps: optimiser steps taken in this epoch.
        step: the run's optimiser step count after it.
        stopped: ``max_steps`` was reached.
        seconds: wall time of its steps (data loading included).
        images: images trained on, over all ranks.
    """

    losses: dict[str, float]
    steps: int
    step: int
    stopped: bool
    seconds: float
    images: int


def step_seed(seed: int, epoch: int, micro: int, rank: int) -> int:
    """The torch seed of one micro-batch (see :class:`StepSettings`)."""
    return (seed * 1_000_003 + epoch * 10_007 + micro * 101 + rank) % (2 ** 31 - 1)


def _reported_terms(model: nn.Module) -> dict[str, float]:
    """Extra per-step values the model reports (the project's RoIHeads keeps the hard/soft
    classification terms and the triplet anchor count of its last forward in ``last_terms``)."""
    heads = getattr(model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model, "roi_heads", None)
    return dict(getattr(heads, "last_terms", {}))


def _forward_backward(net: nn.Module, images: list[torch.Tensor], targets: list[dict[str, torch.Tensor]],
                      device: torch.device, bf16: bool, scale: int, where: str) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    """Losses of one micro-batch, their sum backpropagated divided by ``scale`` (the step's micro-batches)."""
    autocast = torch.autocast(device.type, dtype=torch.bfloat16) if bf16 else contextlib.nullcontext()
    with autocast:
        losses = net(images, targets)
    total = cast(torch.Tensor, sum(losses.values()))
    if not torch.isfinite(total):
        bad = {k: float(v.detach()) for k, v in losses.items()}
        raise InputError(f"training diverged at {where}: losses {bad}; lower finetune.lr")
    (total / scale).backward()
    return losses, total


def train_one_epoch(net: nn.Module, loader: Any, optimizer: torch.optim.Optimizer,
                    scheduler: torch.optim.lr_scheduler.LRScheduler, device: torch.device, epoch: int, step: int,
                    settings: StepSettings = StepSettings(), dist: DistInfo = DistInfo(),
                    on_step: Callable[[dict[str, Any]], None] | None = None) -> EpochResult:
    """One pass over ``loader``: forward, backward, and an optimiser step every ``settings.accum`` micro-batches.

    Args:
        net: the model (or its DDP wrapper); in training mode it maps ``(images, targets)`` to a
            dict of scalar loss tensors.
        loader: iterable of ``(images, targets)`` micro-batches with a length: lists of (3, H, W)
            float tensors and of target dicts (an ``image_index`` entry is dropped).
        optimizer / scheduler: stepped once per optimiser step.
        device: where the batches go.
        epoch: this epoch's index (0-based; seeds and records).
        step: the run's optimiser step count before this epoch.
        settings: accumulation, seed, clipping, precision, ``max_steps``.
        dist: this process's place in a DDP job (gradients sync on the last micro-batch of a step).
        on_step: called with each step's record (epoch, step, lr, images, seconds, images_per_s,
            then every loss term averaged over the step's micro-batches and the ranks).

    Raises:
        InputError: a non-finite loss.
    """
    net.train()
    optimizer.zero_grad(set_to_none=True)
    params = [p for g in optimizer.param_groups for p in g["params"]]
    n_micro, accum = len(loader), settings.accum
    sums: dict[str, float] = {}
    group: dict[str, float] = {}
    n_steps, group_imgs, group_n, seconds, images_done, stopped = 0, 0, 0, 0.0, 0, False
    t_group = time.perf_counter()
    for mi, (images, targets) in enumerate(loader):
        torch.manual_seed(step_seed(settings.seed, epoch, mi, dist.rank))
        images = [im.to(device, non_blocking=True) for im in images]
        targets = [{k: v.to(device) for k, v in t.items() if k != "image_index"} for t in targets]
        group_start = (mi // accum) * accum
        in_group = min(accum, n_micro - group_start)
        last_of_group = (mi + 1 - group_start) == in_group
        sync = contextlib.nullcontext() if (last_of_group or not dist.enabled) else cast(nn.parallel.DistributedDataParallel, net).no_sync()
        with sync:
            losses, total = _forward_backward(net, images, targets, device, settings.bf16, in_group,
                                              f"epoch {epoch + 1}, step {step + 1}")
        for k, v in losses.items():
            group[k] = group.get(k, 0.0) + float(v.detach())
        for k, f in _reported_terms(net).items():
            group[k] = group.get(k, 0.0) + float(f)
        group["loss_total"] = group.get("loss_total", 0.0) + float(total.detach())
        group_imgs += len(images)
        group_n += 1
        if not last_of_group:
            continue
        if settings.grad_clip:
            torch.nn.utils.clip_grad_norm_(params, settings.grad_clip)
        optimizer.step()
        scheduler.step()
        optimizer.zero_grad(set_to_none=True)
        step += 1
        n_steps += 1
        dt = time.perf_counter() - t_group
        seconds += dt
        images_done += group_imgs * dist.world_size
        rec: dict[str, Any] = {"epoch": epoch, "step": step, "lr": optimizer.param_groups[0]["lr"],
                               "images": group_imgs * dist.world_size, "seconds": round(dt, 4),
                               "images_per_s": round(group_imgs * dist.world_size / dt, 3) if dt > 0 else None}
        for k, f in group.items():
            rec[k] = all_reduce_mean(f / group_n, dist, device)
            sums[k] = sums.get(k, 0.0) + rec[k]
        if on_step is not None:
            on_step(rec)
        group, group_imgs, group_n = {}, 0, 0
        t_group = time.perf_counter()
        if settings.max_steps is not None and step >= settings.max_steps:
            stopped = True
            break
    return EpochResult({k: f / max(1, n_steps) for k, f in sums.items()}, n_steps, step, stopped, seconds, images_done)


def evaluate(model: nn.Module, validation: Validation, class_names: Sequence[str], device: torch.device, bf16: bool,
             batch: int) -> dict[str, Any]:
    """``validation``'s scores of ``model`` in eval mode without gradients (its mode is restored after).

    Args:
        model: the detector (unwrapped from DDP).
        validation: the caller's scorer.
        class_names: the detector's task classes.
        device: where the model is.
        bf16: bf16 autocast.
        batch: images per forward pass.

    Returns:
        What ``validation`` returns (see :class:`Validation`).
    """
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            return validation(model, class_names, device, bf16, batch)
    finally:
        model.train(was_training)


def update_best(best: dict[str, Any], rule: str, epoch: int, val_map50: float | None) -> tuple[dict[str, Any], bool]:
    """The best epoch so far after ``epoch`` scored ``val_map50``.

    Args:
        best: ``{"rule", "epoch", "val_map50"}`` of the best epoch so far (``epoch`` None: none yet).
        rule: ``last`` (nothing is ever better) or ``best-val`` (a strictly higher mAP@50 wins,
            so of equal scores the earliest epoch stays).
        epoch: the epoch just finished.
        val_map50: its validation mAP@50 (None: not validated).

    Returns:
        The new best record and whether ``epoch`` is it.
    """
    improved = (rule == "best-val" and val_map50 is not None
                and (best["val_map50"] is None or val_map50 > best["val_map50"]))
    if improved:
        return {"rule": rule, "epoch": epoch, "val_map50": val_map50}, True
    return best, False


def select_checkpoint(last_path: Path, best_path: Path, rule: str, best: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The checkpoint that becomes the run's model, and the selection record.

    Args:
        last_path: the last finished epoch's checkpoint.
        best_path: the best epoch's checkpoint (``best-val`` only; it may be missing when no epoch
            was validated, and then the last epoch is chosen).
        rule: ``last`` or ``best-val``.
        best: the best record (:func:`update_best`).

    Returns:
        ``(checkpoint dict, {"rule", "epoch"[, "val_map50"]})``; ``epoch`` is 0-based.
    """
    if rule == "best-val" and best_path.exists():
        return read_checkpoint(best_path), {"rule": "best-val", "epoch": best["epoch"], "val_map50": best["val_map50"]}
    chosen = read_checkpoint(last_path)
    return chosen, {"rule": "last", "epoch": int(chosen["epoch"]) - 1}
