"""Ignore regions: places in a training image that are neither objects nor background.

A pseudo-labelled frame is not exhaustively labelled: an object the labels missed would train as
background wherever a proposal covers it, and the detector learns to suppress its own
half-confident detections of classes the labels rarely contain. The labels mark such places as
COCO crowd annotations (``iscrowd: 1``), which the training data passes on as the target key
``ignore_boxes`` (M, 4) xyxy px. An anchor (RPN) or proposal (box head) that would be
*background* and lies mostly inside an ignore box (intersection over its own area >= ``ignore_iof``)
is left out of the loss; positives are never affected. The same rule as mmdetection's
``ignore_iof_thr`` and COCO's crowd regions.
"""

from __future__ import annotations

import torch
from torch import nn
from torchvision.models.detection.rpn import RegionProposalNetwork
from torchvision.models.detection.transform import GeneralizedRCNNTransform, resize_boxes

IGNORE_KEY = "ignore_boxes"


def inside_ignore(boxes: torch.Tensor, ignore: torch.Tensor | None, iof: float | None) -> torch.Tensor:
    """Which boxes lie mostly inside an ignore box.

    Args:
        boxes: (N, 4) xyxy.
        ignore: (M, 4) xyxy ignore boxes (None or empty: none).
        iof: threshold on intersection / area of the box (None or <= 0: nothing is ignored).

    Returns:
        (N,) bool.
    """
    n = boxes.shape[0]
    if ignore is None or ignore.numel() == 0 or not iof or iof <= 0 or n == 0:
        return torch.zeros(n, dtype=torch.bool, device=boxes.device)
    ignore = ignore.to(boxes.device, boxes.dtype).reshape(-1, 4)
    lt = torch.maximum(boxes[:, None, :2], ignore[None, :, :2])
    rb = torch.minimum(boxes[:, None, 2:], ignore[None, :, 2:])
    inter = (rb - lt).clamp(min=0).prod(dim=2)
    area = ((boxes[:, 2] - boxes[:, 0]).clamp(min=0) * (boxes[:, 3] - boxes[:, 1]).clamp(min=0))[:, None]
    frac = torch.where(area > 0, inter / area.clamp(min=1e-9), torch.zeros_like(inter))
    return (frac >= iof).any(dim=1)


def ignore_background(labels: torch.Tensor, boxes: torch.Tensor, ignore: torch.Tensor | None,
                      iof: float | None) -> torch.Tensor:
    """``labels`` with background entries (0) inside an ignore box set to -1 (not sampled).

    Args:
        labels: (N,) matcher labels (>= 1 object, 0 background, < 0 already ignored); not modified.
        boxes: (N, 4) xyxy anchors or proposals.
        ignore: (M, 4) xyxy ignore boxes.
        iof: see :func:`inside_ignore`.
    """
    hit = inside_ignore(boxes, ignore, iof)
    if not bool(hit.any()):
        return labels
    out = labels.clone()
    out[(labels == 0) & hit] = -1
    return out


class IgnoreAwareTransform(GeneralizedRCNNTransform):
    """torchvision's transform, also resizing ``ignore_boxes`` with the image."""

    @staticmethod
    def from_transform(stock: GeneralizedRCNNTransform) -> "IgnoreAwareTransform":
        """The same settings as ``stock`` (the transform has no weights)."""
        new = IgnoreAwareTransform.__new__(IgnoreAwareTransform)
        new.__dict__.update(stock.__dict__)
        return new

    def resize(self, image: torch.Tensor, target: dict[str, torch.Tensor] | None = None):
        size = image.shape[-2:]
        image, target = super().resize(image, target)
        if target is not None and IGNORE_KEY in target:
            target[IGNORE_KEY] = resize_boxes(target[IGNORE_KEY].reshape(-1, 4), (int(size[0]), int(size[1])),
                                              (int(image.shape[-2]), int(image.shape[-1])))
        return image, target


class IgnoreAwareRPN(RegionProposalNetwork):
    """torchvision's RPN whose background anchors inside ignore boxes are not sampled.

    Its threshold is the box head's ``loss_config.ignore_iof`` (one setting for both stages),
    read at every forward.
    """

    @staticmethod
    def from_rpn(stock: RegionProposalNetwork, heads: nn.Module) -> "IgnoreAwareRPN":
        """Wrap the submodules and settings of a stock RPN (same state-dict keys).

        Args:
            stock: torchvision's RPN.
            heads: the box head whose ``loss_config`` holds ``ignore_iof``.
        """
        new = IgnoreAwareRPN.__new__(IgnoreAwareRPN)
        new.__dict__.update(stock.__dict__)
        # a plain list, so that the heads are not registered (and saved) a second time
        new._heads = [heads]
        return new

    @property
    def ignore_iof(self) -> float | None:
        """See :func:`inside_ignore` (None: the stock RPN)."""
        return self._heads[0].loss_config.ignore_iof

    def assign_targets_to_anchors(self, anchors, targets):
        labels, matched = super().assign_targets_to_anchors(anchors, targets)
        iof = self.ignore_iof
        if iof:
            labels = [ignore_background(lab, a, t.get(IGNORE_KEY), iof) for lab, a, t in zip(labels, anchors, targets)]
        return labels, matched
