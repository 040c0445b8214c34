"""Typed configuration of the detector: architecture and inference settings.

Every default is torchvision's (for the ResNet50-FPN models of the paper) or says why it differs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.errors import InputError

#: Architecture names, their aliases, and what they are.
ARCHITECTURES: dict[str, str] = {
    "maskrcnn_resnet50_fpn": "Mask R-CNN ResNet50-FPN (torchvision v1, the paper's detector)",
    "maskrcnn_resnet50_fpn_v2": "Mask R-CNN ResNet50-FPN v2 (torchvision, improved recipe)",
    "maskrcnn_mobilenet_v3_fpn": "compact Mask R-CNN MobileNetV3-Large-FPN with slim heads (CPU)",
}
ALIASES: dict[str, str] = {
    "r50": "maskrcnn_resnet50_fpn", "resnet50_fpn": "maskrcnn_resnet50_fpn", "v1": "maskrcnn_resnet50_fpn",
    "r50v2": "maskrcnn_resnet50_fpn_v2", "resnet50_fpn_v2": "maskrcnn_resnet50_fpn_v2", "v2": "maskrcnn_resnet50_fpn_v2",
    "compact": "maskrcnn_mobilenet_v3_fpn", "mobilenet": "maskrcnn_mobilenet_v3_fpn",
    "mobilenet_v3_fpn": "maskrcnn_mobilenet_v3_fpn",
}


def resolve_arch(name: str) -> str:
    """Canonical architecture name of ``name`` (or an alias).

    Raises:
        InputError: for an unknown name.
    """
    key = name.strip().lower().replace("-", "_")
    key = ALIASES.get(key, key)
    if key not in ARCHITECTURES:
        raise InputError(f"unknown detector architecture {name!r} (known: {', '.join(ARCHITECTURES)}; aliases: {', '.join(ALIASES)})")
    return key


@dataclass(frozen=True)
class ModelConfig:
    """How a detector is built (everything needed to rebuild it from a checkpoint).

    Attributes:
        arch: canonical architecture name (see :data:`ARCHITECTURES`).
        class_names: the detector's object classes in label order 1..K (label 0 is background).
        min_size: shorter image side after the model's internal resize (px).
        max_size: longer side limit of that resize (px).
        box_score_thresh: detections below this score are dropped (torchvision: 0.05).
        box_nms_thresh: per-class NMS IoU (torchvision: 0.5).
        box_detections_per_img: at most this many detections per image (torchvision: 100).
        rpn_pre_nms_top_n_train / rpn_post_nms_top_n_train / rpn_pre_nms_top_n_test /
            rpn_post_nms_top_n_test: RPN proposal counts per FPN level / per image (torchvision:
            2000/2000/1000/1000).
        box_batch_size_per_image: sampled proposals per image for the box losses (torchvision: 512).
        embed_dim: width of the projection head used by the triplet loss (ours: 128).
        embed_hidden: hidden width of that projection head (ours: 256).
        frozen_bn: replace every BatchNorm by a frozen one (fine-tuning with small batches, as
            torchvision does for pretrained models). False trains BatchNorm (pretraining from scratch).
        trainable_backbone_layers: backbone stages left trainable, counted from the top (None: all).
        fpn_channels: FPN width (compact model only; the ResNet50 models use 256).
        box_representation: box-head feature width (compact model only; ResNet50: 1024).
        mask_layers: conv widths of the mask head (compact model only; ResNet50: 4 x 256).
        anchor_sizes: one tuple of anchor sizes (px) per FPN level (compact model only).
    """

    arch: str = "maskrcnn_resnet50_fpn"
    class_names: tuple[str, ...] = DEFAULT_TASK_CLASSES
    min_size: int = 800
    max_size: int = 1333
    box_score_thresh: float = 0.05
    box_nms_thresh: float = 0.5
    box_detections_per_img: int = 100
    rpn_pre_nms_top_n_train: int = 2000
    rpn_post_nms_top_n_train: int = 2000
    rpn_pre_nms_top_n_test: int = 1000
    rpn_post_nms_top_n_test: int = 1000
    box_batch_size_per_image: int = 512
    embed_dim: int = 128
    embed_hidden: int = 256
    frozen_bn: bool = True
    trainable_backbone_layers: int | None = None
    fpn_channels: int = 256
    box_representation: int = 1024
    mask_layers: tuple[int, ...] = (256, 256, 256, 256)
    anchor_sizes: tuple[tuple[int, ...], ...] = ((32,), (64,), (128,), (256,), (512,))

    @property
    def num_classes(self) -> int:
        """K, the number of object classes (the heads have K + 1 outputs)."""
        return len(self.class_names)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["class_names"] = list(self.class_names)
        d["mask_layers"] = list(self.mask_layers)
        d["anchor_sizes"] = [list(a) for a in self.anchor_sizes]
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "ModelConfig":
        """Rebuild from :meth:`to_dict` output (unknown keys raise InputError)."""
        names = {f.name for f in dataclasses.fields(ModelConfig)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise InputError(f"model config has unknown keys {unknown}: made by a newer lookaround?")
        d = dict(d)
        if "class_names" in d:
            d["class_names"] = tuple(d["class_names"])
        if "mask_layers" in d:
            d["mask_layers"] = tuple(int(x) for x in d["mask_layers"])
        if "anchor_sizes" in d:
            d["anchor_sizes"] = tuple(tuple(int(x) for x in a) for a in d["anchor_sizes"])
        if "arch" in d:
            d["arch"] = resolve_arch(d["arch"])
        return ModelConfig(**d)

    def replace(self, **kw: Any) -> "ModelConfig":
        return dataclasses.replace(self, **kw)


def box_feature_dim(cfg: ModelConfig) -> int:
    """Width D of the box-head feature vector of ``cfg``'s architecture."""
    return 1024 if resolve_arch(cfg.arch) != "maskrcnn_mobilenet_v3_fpn" else cfg.box_representation


def compact_config(class_names: tuple[str, ...] = DEFAULT_TASK_CLASSES, **kw: Any) -> ModelConfig:
    """The compact CPU detector: MobileNetV3-Large with a 128-channel FPN over strides 8/16/32,
    a 256-wide box head, a two-layer 128-wide mask head and slim RPN/ROI sampling.

    Sized for 320x240 images (``min_size`` 240 keeps them at native resolution).
    """
    base = dict(
        arch="maskrcnn_mobilenet_v3_fpn", class_names=tuple(class_names), min_size=240, max_size=320,
        rpn_pre_nms_top_n_train=600, rpn_post_nms_top_n_train=300,
        rpn_pre_nms_top_n_test=300, rpn_post_nms_top_n_test=150,
        box_batch_size_per_image=128, fpn_channels=128, box_representation=256, mask_layers=(128, 128),
        anchor_sizes=((16, 24), (32, 48), (64, 96), (128, 192)),
    )
    base.update(kw)
    return ModelConfig(**base)  # type: ignore[arg-type]


def default_config(arch: str, class_names: tuple[str, ...] = DEFAULT_TASK_CLASSES, **kw: Any) -> ModelConfig:
    """The default :class:`ModelConfig` of an architecture (name or alias)."""
    arch = resolve_arch(arch)
    if arch == "maskrcnn_mobilenet_v3_fpn":
        return compact_config(class_names, **kw)
    return ModelConfig(arch=arch, class_names=tuple(class_names), **kw)


@dataclass(frozen=True)
class InferenceConfig:
    """How ``detect`` runs a detector over a dataset.

    Attributes:
        batch_size: images per forward pass.
        device: ``"auto"`` (CUDA when present, else CPU), ``"cpu"``, ``"cuda"`` or ``"cuda:N"``.
        precision: ``"auto"``, ``"fp32"`` or ``"bf16"``. ``auto`` is bf16 autocast on CPUs with
            native bf16 (AVX512-BF16/AMX), where it is faster and gives the same detections within
            noise (benchmarks/results/bench_detector.md), fp32 elsewhere and on CUDA.
        channels_last: use channels_last memory format (``None``: with bf16 on the CPU for the
            ResNet50 models, where it helps; not for the compact MobileNet, where it does not).
        mask_threshold: mask probability threshold (torchvision convention: 0.5).
        score_thresh: override of the model's ``box_score_thresh`` (None: keep it).
        chunk_size: frames per cache chunk file (resumption granularity).
        threads: torch CPU threads (None: torch's default).
    """

    batch_size: int = 2
    device: str = "auto"
    precision: str = "auto"
    channels_last: bool | None = None
    mask_threshold: float = 0.5
    score_thresh: float | None = None
    chunk_size: int = 32
    threads: int | None = None

    def result_settings(self) -> dict[str, Any]:
        """The settings that change results (part of the cache key)."""
        return {"mask_threshold": self.mask_threshold, "score_thresh": self.score_thresh}


@dataclass(frozen=True)
class LossConfig:
    """Disagreement Reconciliation losses (paper defaults).

    Attributes:
        use_soft: mix the soft-target cross-entropy into the classification loss.
        soft_alpha: ``(1 - alpha) * CE(hard) + alpha * CE(soft)``; paper: 0.7.
        use_triplet: add the batch-hard triplet loss on box-head embeddings.
        triplet_margin: paper: 0.3.
        triplet_weight: weight of the triplet term in the total loss (ours: 1.0).
        triplet_per_instance: positive proposals sampled per (image, instance) (ours: 4).
        ignore_iof: anchors and proposals that would be background and lie inside a target's
            ignore box (crowd annotation) by at least this fraction of their area are left out
            of the RPN and box-head losses (:mod:`lookaround_cli.detection.ignore`; ours: 0.5,
            mmdetection's ``ignore_iof_thr``). None: crowd annotations are not used.
        distill_weight: weight beta of the KL term that keeps sampled background proposals close
            to the starting detector's class distribution (:mod:`lookaround_cli.detection.distill`;
            our addition; 0, the paper's recipe, switches it off). Needs starting weights.
    """

    use_soft: bool = True
    soft_alpha: float = 0.7
    use_triplet: bool = True
    triplet_margin: float = 0.3
    triplet_weight: float = 1.0
    triplet_per_instance: int = 4
    ignore_iof: float | None = 0.5
    distill_weight: float = 0.0

    def validate(self) -> None:
        if not 0.0 <= self.soft_alpha <= 1.0:
            raise InputError(f"soft_alpha must be in [0, 1], got {self.soft_alpha}")
        if self.triplet_margin < 0:
            raise InputError(f"triplet_margin must be >= 0, got {self.triplet_margin}")
        if self.triplet_per_instance < 1:
            raise InputError(f"triplet_per_instance must be >= 1, got {self.triplet_per_instance}")
        if self.ignore_iof is not None and not 0.0 < self.ignore_iof <= 1.0:
            raise InputError(f"ignore_iof must be in (0, 1] or null, got {self.ignore_iof}")
        if not self.distill_weight >= 0:
            raise InputError(f"distill_weight must be >= 0, got {self.distill_weight}")


__all__ = ["ARCHITECTURES", "ALIASES", "resolve_arch", "ModelConfig", "box_feature_dim", "compact_config", "default_config",
           "InferenceConfig", "LossConfig"]
