"""Model builders: torchvision Mask R-CNN (ResNet50-FPN v1/v2) and a compact MobileNetV3-FPN.

Every builder starts from random weights (``weights=None, weights_backbone=None``): weights come
from a checkpoint (:mod:`lookaround_cli.detection.checkpoint`), never from the network here.
The stock ``RoIHeads`` is replaced by :class:`ProbRoIHeads` (same state-dict keys plus
``roi_heads.embed_head.*``).
"""

from __future__ import annotations

from functools import partial

import torch
from torch import nn
from torchvision.models import mobilenet_v3_large
from torchvision.models.detection import MaskRCNN, maskrcnn_resnet50_fpn, maskrcnn_resnet50_fpn_v2
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.backbone_utils import BackboneWithFPN
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.mask_rcnn import MaskRCNNHeads, MaskRCNNPredictor
from torchvision.models.detection.rpn import RPNHead
from torchvision.ops import MultiScaleRoIAlign
from torchvision.ops.feature_pyramid_network import LastLevelMaxPool
from torchvision.ops.misc import FrozenBatchNorm2d

from lookaround_cli.detection.config import LossConfig, ModelConfig, box_feature_dim, resolve_arch
from lookaround_cli.detection.ignore import IgnoreAwareRPN, IgnoreAwareTransform
from lookaround_cli.detection.roi_heads import ProbRoIHeads


def _common_kwargs(cfg: ModelConfig) -> dict:
    return dict(
        min_size=cfg.min_size, max_size=cfg.max_size,
        rpn_pre_nms_top_n_train=cfg.rpn_pre_nms_top_n_train, rpn_post_nms_top_n_train=cfg.rpn_post_nms_top_n_train,
        rpn_pre_nms_top_n_test=cfg.rpn_pre_nms_top_n_test, rpn_post_nms_top_n_test=cfg.rpn_post_nms_top_n_test,
        box_score_thresh=cfg.box_score_thresh, box_nms_thresh=cfg.box_nms_thresh,
        box_detections_per_img=cfg.box_detections_per_img, box_batch_size_per_image=cfg.box_batch_size_per_image,
    )


def build_stock_model(cfg: ModelConfig) -> MaskRCNN:
    """The torchvision model of ``cfg`` with its stock RoIHeads (random weights, BatchNorm trainable).

    Used by :func:`build_detector` and by the test that compares both heads.
    """
    arch = resolve_arch(cfg.arch)
    n = cfg.num_classes + 1
    kw = _common_kwargs(cfg)
    if arch == "maskrcnn_resnet50_fpn":
        model = maskrcnn_resnet50_fpn(weights=None, weights_backbone=None, num_classes=n, **kw)
    elif arch == "maskrcnn_resnet50_fpn_v2":
        model = maskrcnn_resnet50_fpn_v2(weights=None, weights_backbone=None, num_classes=n, **kw)
    else:
        return _compact_model(cfg, kw)
    _freeze_resnet_stages(model, _layers(cfg, 5))
    return model


def _freeze_resnet_stages(model: MaskRCNN, trainable: int) -> None:
    """Leave the top ``trainable`` of (layer4, layer3, layer2, layer1, conv1) trainable (torchvision's rule)."""
    if not 0 <= trainable <= 5:
        raise ValueError(f"trainable_backbone_layers must be in 0..5, got {trainable}")
    keep = ["layer4", "layer3", "layer2", "layer1", "conv1"][:trainable]
    if trainable == 5:
        keep.append("bn1")
    for name, p in model.backbone.body.named_parameters():
        if all(not name.startswith(k) for k in keep):
            p.requires_grad_(False)


def _layers(cfg: ModelConfig, full: int) -> int:
    return full if cfg.trainable_backbone_layers is None else int(cfg.trainable_backbone_layers)


def _compact_model(cfg: ModelConfig, kw: dict) -> MaskRCNN:
    """MobileNetV3-Large, FPN on the stride 8/16/32 stages (+ max-pool level), slim heads."""
    body = mobilenet_v3_large(weights=None, norm_layer=partial(nn.BatchNorm2d, eps=0.001, momentum=0.01)).features
    stage_indices = [0] + [i for i, b in enumerate(body) if getattr(b, "_is_cn", False)] + [len(body) - 1]
    num_stages = len(stage_indices)
    trainable = _layers(cfg, num_stages)
    freeze_before = len(body) if trainable == 0 else stage_indices[num_stages - trainable]
    for b in body[:freeze_before]:
        for p in b.parameters():
            p.requires_grad_(False)
    returned = [num_stages - 3, num_stages - 2, num_stages - 1]
    return_layers = {f"{stage_indices[k]}": str(v) for v, k in enumerate(returned)}
    in_channels = [body[stage_indices[i]].out_channels for i in returned]
    c = cfg.fpn_channels
    backbone = BackboneWithFPN(body, return_layers, in_channels, c, extra_blocks=LastLevelMaxPool())
    levels = len(returned) + 1
    if len(cfg.anchor_sizes) != levels:
        raise ValueError(f"compact model needs {levels} anchor-size tuples, got {len(cfg.anchor_sizes)}")
    anchors = AnchorGenerator(cfg.anchor_sizes, ((0.5, 1.0, 2.0),) * levels)
    names = [str(v) for v in range(len(returned))]
    rep = cfg.box_representation
    ml = tuple(cfg.mask_layers)
    return MaskRCNN(
        backbone, num_classes=None,
        rpn_anchor_generator=anchors, rpn_head=RPNHead(c, anchors.num_anchors_per_location()[0]),
        box_roi_pool=MultiScaleRoIAlign(names, 7, 2), box_head=TwoMLPHead(c * 49, rep),
        box_predictor=FastRCNNPredictor(rep, cfg.num_classes + 1),
        mask_roi_pool=MultiScaleRoIAlign(names, 14, 2), mask_head=MaskRCNNHeads(c, ml, 1),
        mask_predictor=MaskRCNNPredictor(ml[-1], ml[-1], cfg.num_classes + 1),
        **kw,
    )


def freeze_batchnorm(module: nn.Module) -> nn.Module:
    """Replace every ``BatchNorm2d`` below ``module`` by a ``FrozenBatchNorm2d`` with its statistics.

    Returns the (possibly new) module; state-dict keys are unchanged except that
    ``num_batches_tracked`` disappears.
    """
    if isinstance(module, nn.BatchNorm2d):
        frozen = FrozenBatchNorm2d(module.num_features, eps=module.eps)
        with torch.no_grad():
            if module.affine:
                frozen.weight.copy_(module.weight)
                frozen.bias.copy_(module.bias)
            if module.running_mean is not None:
                frozen.running_mean.copy_(module.running_mean)
                frozen.running_var.copy_(module.running_var)
        return frozen
    for name, child in list(module.named_children()):
        new = freeze_batchnorm(child)
        if new is not child:
            setattr(module, name, new)
    return module


def build_detector(cfg: ModelConfig, loss_config: LossConfig | None = None) -> MaskRCNN:
    """A Mask R-CNN of ``cfg`` with :class:`ProbRoIHeads`, random weights.

    With ``cfg.frozen_bn`` every BatchNorm is a ``FrozenBatchNorm2d`` (identity statistics until
    weights are loaded; loading a checkpoint trained with BatchNorm fills them).
    """
    model = build_stock_model(cfg)
    model.roi_heads = ProbRoIHeads.from_roi_heads(model.roi_heads, box_feature_dim(cfg), cfg.embed_hidden,
                                                  cfg.embed_dim, loss_config)
    model.rpn = IgnoreAwareRPN.from_rpn(model.rpn, model.roi_heads)
    model.transform = IgnoreAwareTransform.from_transform(model.transform)
    if cfg.frozen_bn:
        freeze_batchnorm(model)
    return model


def count_parameters(model: nn.Module) -> int:
    """Number of parameters and buffers' elements that a checkpoint stores."""
    return sum(t.numel() for t in model.state_dict().values())
