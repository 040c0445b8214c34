"""Validation during fine-tuning: mAP@50 on held-out labels after each epoch.

The training engine takes it as a callback (:class:`lookaround_cli.detection.train_loop.Validation`),
so :mod:`lookaround_cli.detection` never imports this package; ``lookaround finetune --val`` builds
one and hands it in.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from lookaround_cli.detection.inference import forward_images
from lookaround_cli.detection.train_data import LabelSource
from lookaround_cli.errors import InputError
from lookaround_cli.evaluation.coco_eval import evaluate_boxes
from lookaround_cli.evaluation.predictions import detections_to_results
from lookaround_cli.io.dataset import read_rgb


@dataclass
class _ValSet:
    source: LabelSource
    gt: dict
    images: list[tuple[int, Path]]


def _load(src: LabelSource, max_images: int | None) -> _ValSet:
    """The labels of one source, thinned evenly to ``max_images`` images."""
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
    return _ValSet(src, gt, ims)


class HeldOutValidation:
    """Box mAP@50 of the detector being trained on each of ``sources`` (never the test set), and their mean.

    Args:
        sources: validation datasets and their labels (COCO, ``file_name`` relative to the dataset).
        max_images: score at most this many images per source, spread evenly (None: all).

    Raises:
        InputError: a source's labels file is missing.
    """

    def __init__(self, sources: Sequence[LabelSource], max_images: int | None = None) -> None:
        self._sources = list(sources)
        self._sets = [_load(s, max_images) for s in self._sources]

    @property
    def sources(self) -> Sequence[LabelSource]:
        return self._sources

    def __call__(self, model: nn.Module, class_names: Sequence[str], device: torch.device, bf16: bool,
                 batch: int) -> dict[str, Any]:
        """Scores of an eval-mode ``model`` (see :class:`lookaround_cli.detection.train_loop.Validation`)."""
        per = []
        for vs in self._sets:
            dets = []
            for b in range(0, len(vs.images), batch):
                chunk = vs.images[b:b + batch]
                outs = forward_images(model, [read_rgb(p) for _, p in chunk], device, bf16)
                for (img_id, _), o in zip(chunk, outs):
                    dets.append((img_id, o["boxes"].cpu().numpy(), o["scores"].cpu().numpy(), o["labels"].cpu().numpy()))
            res = evaluate_boxes(vs.gt, detections_to_results(dets, tuple(class_names), vs.gt))
            per.append({"labels": str(vs.source.labels_path()), "map50": res.map50, "map": res.map})
        return {"map50": float(np.mean([p["map50"] for p in per])) if per else None, "per_source": per}
