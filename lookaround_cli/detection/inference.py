"""Batched detector inference: images in, :class:`FrameDetections` (task class space) out.

Devices and precision: CUDA when present (fp32), otherwise the CPU, where bf16 autocast with
channels_last weights is used on CPUs with native bf16 (see :func:`resolve_precision`).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, cast

import numpy as np
import torch
from torch import nn

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.detection.checkpoint import LoadedWeights, build_from_weights, load_weights
from lookaround_cli.detection.class_map import ClassMap
from lookaround_cli.detection.config import InferenceConfig, ModelConfig
from lookaround_cli.errors import InputError


def cpu_has_native_bf16() -> bool:
    """True when the CPU advertises AVX512-BF16 or AMX-BF16 (Linux ``/proc/cpuinfo``)."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "avx512_bf16" in flags or "amx_bf16" in flags


def resolve_device(name: str) -> torch.device:
    """``auto`` -> CUDA when available, else CPU.

    Raises:
        InputError: CUDA asked for but absent.
    """
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(name)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise InputError(f"inference.device {name}: CUDA is not available on this machine (use inference.device cpu)")
    return dev


def resolve_precision(precision: str, device: torch.device, channels_last: bool | None = None,
                      arch: str = "maskrcnn_resnet50_fpn") -> tuple[bool, bool]:
    """``(bf16_autocast, channels_last)`` for a precision setting on a device.

    ``auto`` (measured in benchmarks/results/bench_detector.md): bf16 autocast on CPUs with native
    bf16 (AVX512-BF16/AMX), fp32 on other CPUs and on CUDA. channels_last (when not given) goes with
    bf16 on the CPU for the ResNet50 models only: it doubles their bf16 speed (0.51 -> 0.79
    frames/s, 2.2x fp32) but slows the depthwise MobileNet down (12.4 -> 11.8 frames/s; bf16
    alone is 1.16x fp32 there). bf16 detections match fp32 ones (96.6 % of those scoring >= 0.3
    at IoU >= 0.9 with the same label, scores within 0.03, mAP@50 42.7 vs 42.1).
    """
    if precision not in ("auto", "fp32", "bf16"):
        raise InputError(f"inference.precision must be auto, fp32 or bf16, got {precision!r}")
    if precision == "auto":
        bf16 = device.type == "cpu" and cpu_has_native_bf16()
    else:
        bf16 = precision == "bf16"
    if channels_last is None:
        cl = bf16 and device.type == "cpu" and arch != "maskrcnn_mobilenet_v3_fpn"
    else:
        cl = bool(channels_last)
    return bf16, cl


@torch.inference_mode()
def forward_images(model: nn.Module, images: list[np.ndarray], device: torch.device, bf16: bool) -> list[dict[str, torch.Tensor]]:
    """Run an eval-mode detector on (H, W, 3) uint8 RGB images; outputs as float32 tensors.

    Args:
        model: the detector (already on ``device``, in eval mode).
        images: RGB images.
        device: where to run.
        bf16: bf16 autocast.
    """
    tensors = []
    for im in images:
        if im.ndim != 3 or im.shape[2] != 3 or im.dtype != np.uint8:
            raise ValueError(f"images must be HxWx3 uint8, got {im.dtype} {im.shape}")
        tensors.append(torch.from_numpy(np.ascontiguousarray(im)).to(device).permute(2, 0, 1).float().div_(255.0))
    ctx = torch.autocast(device.type, dtype=torch.bfloat16) if bf16 else contextlib.nullcontext()
    with ctx:
        out = model(tensors)
    return [{k: v.float() if v.is_floating_point() else v for k, v in o.items()} for o in out]


@dataclass
class DetectorInfo:
    """Identity of a loaded detector (recorded with its outputs).

    Attributes:
        model_config: how it was built.
        class_map: detector labels -> task classes.
        sha256: checkpoint hash.
        source: checkpoint path or hub name.
    """

    model_config: ModelConfig
    class_map: ClassMap
    sha256: str
    source: str

    def to_dict(self) -> dict[str, Any]:
        return {"model_config": self.model_config.to_dict(), "class_map": self.class_map.to_dict(),
                "sha256": self.sha256, "source": self.source}


class Detector:
    """A loaded detector that turns RGB images into task-space :class:`FrameDetections`.

    Args:
        model: a Mask R-CNN with :class:`~lookaround_cli.detection.roi_heads.ProbRoIHeads`.
        info: its identity and class map.
        config: inference settings.
    """

    def __init__(self, model: nn.Module, info: DetectorInfo, config: InferenceConfig = InferenceConfig()) -> None:
        self.info = info
        self.config = config
        self.device = resolve_device(config.device)
        self.bf16, self.channels_last = resolve_precision(config.precision, self.device, config.channels_last,
                                                          info.model_config.arch)
        if config.threads:
            torch.set_num_threads(int(config.threads))
        if config.score_thresh is not None:
            cast(Any, model.roi_heads).score_thresh = float(config.score_thresh)
        model = model.eval().to(self.device)
        if self.channels_last:
            model = model.to(memory_format=torch.channels_last)
        self.model = model

    @staticmethod
    def from_weights(weights: str | Path, task_classes: tuple[str, ...] | None = None, arch: str | None = None,
                     class_names: tuple[str, ...] | None = None, config: InferenceConfig = InferenceConfig(),
                     overrides: dict[str, Any] | None = None) -> "Detector":
        """Load a checkpoint (or ``DEFAULT`` hub weights) and map its classes to ``task_classes``.

        Args:
            weights: checkpoint path or ``"DEFAULT"``.
            task_classes: the task class list (default: the paper's six for a COCO-sized label
                space of 80+ classes, else the detector's own classes).
            arch: architecture of a plain state dict / hub weights.
            class_names: class names of a plain state dict that is not COCO.
            config: inference settings.
            overrides: ModelConfig fields to change (``min_size``, ``max_size``, ...).
        """
        loaded: LoadedWeights = load_weights(weights, arch, class_names, overrides)
        if task_classes:
            task = tuple(task_classes)
        elif len(loaded.model_config.class_names) >= 80:
            task = DEFAULT_TASK_CLASSES
        else:
            task = loaded.model_config.class_names
        cmap = ClassMap.from_names(loaded.model_config.class_names, task)
        model = build_from_weights(loaded)
        return Detector(model, DetectorInfo(loaded.model_config, cmap, loaded.sha256, loaded.source), config)

    def raw(self, images: list[np.ndarray]) -> list[dict[str, torch.Tensor]]:
        """The model's outputs (detector label space) for (H, W, 3) uint8 RGB images."""
        return forward_images(self.model, images, self.device, self.bf16)

    def __call__(self, images: list[np.ndarray]) -> list[FrameDetections]:
        """Detect objects in a batch of (H, W, 3) uint8 RGB images."""
        outs = self.raw(images)
        return [self.to_frame(o, im.shape[0], im.shape[1]) for o, im in zip(outs, images)]

    def to_frame(self, out: dict[str, torch.Tensor], height: int, width: int) -> FrameDetections:
        """Map one raw output to the task class space (dropping other classes, merging duplicates)."""
        cmap = self.info.class_map
        k = cmap.num_task_classes
        labels_src = out["labels"].cpu().numpy()
        if labels_src.size == 0:
            fd = FrameDetections.empty(height, width, k)
            fd.features = np.zeros((0, out["features"].shape[1]), np.float32)
            return fd
        task_labels = cmap.map_labels(labels_src)
        keep = task_labels > 0
        if not cmap.is_identity and keep.any():
            # One proposal can give several source classes mapped to one task class: keep the first
            # (highest-scoring, as NMS output is sorted by score).
            prop = out["proposal_index"].cpu().numpy()
            seen: set[tuple[int, int]] = set()
            for i in np.where(keep)[0]:
                key = (int(prop[i]), int(task_labels[i]))
                if key in seen:
                    keep[i] = False
                seen.add(key)
        idx = np.where(keep)[0]
        probs = cmap.map_probs(out["class_probs"].cpu().numpy()[idx])
        labels = task_labels[idx]
        scores = probs[np.arange(len(idx)), labels] if len(idx) else np.zeros(0, np.float32)
        masks = (out["masks"][idx, 0] > self.config.mask_threshold).cpu().numpy() if len(idx) else np.zeros((0, height, width), bool)
        return FrameDetections(masks=masks, class_probs=probs, scores=scores, labels=labels,
                               boxes=out["boxes"].cpu().numpy()[idx], features=out["features"].cpu().numpy()[idx])

    def iter_batches(self, images: Iterator[np.ndarray]) -> Iterator[FrameDetections]:
        """Detect over a stream of images in batches of ``config.batch_size``."""
        batch: list[np.ndarray] = []
        for im in images:
            batch.append(im)
            if len(batch) == self.config.batch_size:
                yield from self(batch)
                batch = []
        if batch:
            yield from self(batch)
