"""A Mask R-CNN RoIHeads that keeps each detection's proposal through post-processing.

In evaluation mode every detection carries, besides the stock ``boxes/labels/scores/masks``:

- ``class_probs``: (N, K+1) the full softmax row of the proposal it was scored from
  (``scores[n] == class_probs[n, labels[n]]``);
- ``features``: (N, D) the box-head feature vector of that proposal;
- ``proposal_index``: (N,) the proposal's index in the image's proposal list.

Boxes, scores, labels and masks are computed exactly as torchvision's ``RoIHeads`` does (the
post-processing below is the stock sequence of operations with an index carried along).

In training mode it computes the standard losses, with the classification loss replaced by the
soft/hard mixture and an optional batch-hard triplet loss on L2-normalised projections of the box
features of positive proposals, grouped by the ``instance_ids`` of their matched targets. Extra
target keys: ``class_probs`` (M, K+1) float soft targets and ``instance_ids`` (M,) int64 (-1 =
unknown), ``ignore_boxes`` (M, 4) xyxy regions whose background proposals are not sampled
(:mod:`lookaround_cli.detection.ignore`). With a teacher attached and ``distill_weight`` > 0, a
KL term keeps background proposals close to it (:mod:`lookaround_cli.detection.distill`). The per-term values of the last step are kept in :attr:`ProbRoIHeads.last_terms`.
"""

from __future__ import annotations

from typing import Optional

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models.detection.roi_heads import RoIHeads, maskrcnn_inference, maskrcnn_loss
from torchvision.ops import boxes as box_ops

from lookaround_cli.detection.config import LossConfig
from lookaround_cli.detection.distill import background_distillation
from lookaround_cli.detection.ignore import IGNORE_KEY, ignore_background
from lookaround_cli.detection.losses import batch_hard_triplet_loss, mixed_classification_loss


def make_embed_head(in_dim: int, hidden: int, out_dim: int) -> nn.Module:
    """Projection head of the triplet loss: Linear-ReLU-Linear (L2 normalisation applied after)."""
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, out_dim))


class ProbRoIHeads(RoIHeads):
    """RoIHeads returning per-detection class-probability rows and box features.

    Construct with :meth:`from_roi_heads` from a stock ``RoIHeads`` (same submodules, same
    state-dict keys, plus ``embed_head.*``).

    Attributes:
        embed_head: projection head for the triplet loss.
        loss_config: the Disagreement Reconciliation loss settings used in training.
        last_terms: detached per-term values of the last training forward
            (``loss_cls_hard``, ``loss_cls_soft``, ``loss_triplet``, ``triplet_anchors``).
    """

    def __init__(self, *args, embed_head: nn.Module | None = None, loss_config: LossConfig | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.embed_head = embed_head
        self.loss_config = loss_config or LossConfig()
        self.last_terms: dict[str, float] = {}
        self._ignore: list[torch.Tensor | None] | None = None
        self.teacher = None  # a distill.Teacher while fine-tuning with distill_weight > 0

    @staticmethod
    def from_roi_heads(stock: RoIHeads, feature_dim: int, embed_hidden: int = 256, embed_dim: int = 128,
                       loss_config: LossConfig | None = None) -> "ProbRoIHeads":
        """Wrap the submodules and settings of a stock ``RoIHeads``.

        Args:
            stock: torchvision RoIHeads (with a mask branch; keypoints are not supported).
            feature_dim: width D of the box head's output.
            embed_hidden: hidden width of the projection head.
            embed_dim: projection width.
            loss_config: training losses.
        """
        if stock.keypoint_predictor is not None:
            raise ValueError("keypoint heads are not supported")
        new = ProbRoIHeads(
            stock.box_roi_pool, stock.box_head, stock.box_predictor,
            0.5, 0.5, 512, 0.25, None, stock.score_thresh, stock.nms_thresh, stock.detections_per_img,
            stock.mask_roi_pool, stock.mask_head, stock.mask_predictor,
            embed_head=make_embed_head(feature_dim, embed_hidden, embed_dim), loss_config=loss_config,
        )
        # Training-time matcher/sampler/coder exactly as configured on the stock heads.
        new.proposal_matcher = stock.proposal_matcher
        new.fg_bg_sampler = stock.fg_bg_sampler
        new.box_coder = stock.box_coder
        return new

    # ------------------------------------------------------------------ inference
    def postprocess_with_index(
        self, class_logits: torch.Tensor, box_regression: torch.Tensor, proposals: list[torch.Tensor],
        image_shapes: list[tuple[int, int]],
    ) -> tuple[list[torch.Tensor], list[torch.Tensor], list[torch.Tensor], list[torch.Tensor], list[torch.Tensor]]:
        """torchvision's ``postprocess_detections``, also returning each detection's proposal index.

        Returns:
            Per image: boxes (n, 4), scores (n,), labels (n,), proposal indices (n,) and the
            (P, K+1) softmax of all the image's proposals.
        """
        device = class_logits.device
        num_classes = class_logits.shape[-1]
        boxes_per_image = [b.shape[0] for b in proposals]
        pred_boxes = self.box_coder.decode(box_regression, proposals)
        pred_scores = F.softmax(class_logits, -1)
        all_boxes, all_scores, all_labels, all_index, all_probs = [], [], [], [], []
        for boxes, scores, image_shape in zip(pred_boxes.split(boxes_per_image, 0),
                                              pred_scores.split(boxes_per_image, 0), image_shapes):
            probs = scores
            boxes = box_ops.clip_boxes_to_image(boxes, image_shape)
            labels = torch.arange(num_classes, device=device).view(1, -1).expand_as(scores)
            index = torch.arange(scores.shape[0], device=device).view(-1, 1).expand_as(scores)
            boxes, scores, labels, index = boxes[:, 1:], scores[:, 1:], labels[:, 1:], index[:, 1:]
            boxes = boxes.reshape(-1, 4)
            scores, labels, index = scores.reshape(-1), labels.reshape(-1), index.reshape(-1)
            inds = torch.where(scores > self.score_thresh)[0]
            boxes, scores, labels, index = boxes[inds], scores[inds], labels[inds], index[inds]
            keep = box_ops.remove_small_boxes(boxes, min_size=1e-2)
            boxes, scores, labels, index = boxes[keep], scores[keep], labels[keep], index[keep]
            keep = box_ops.batched_nms(boxes, scores, labels, self.nms_thresh)[: self.detections_per_img]
            all_boxes.append(boxes[keep])
            all_scores.append(scores[keep])
            all_labels.append(labels[keep])
            all_index.append(index[keep])
            all_probs.append(probs)
        return all_boxes, all_scores, all_labels, all_index, all_probs

    # ------------------------------------------------------------------ training
    def select_training_samples(self, proposals, targets):
        # the stock sampler calls assign_targets_to_proposals with boxes and labels only
        self._ignore = [t.get(IGNORE_KEY) for t in targets]
        try:
            return super().select_training_samples(proposals, targets)
        finally:
            self._ignore = None

    def assign_targets_to_proposals(self, proposals, gt_boxes, gt_labels):
        matched_idxs, labels = super().assign_targets_to_proposals(proposals, gt_boxes, gt_labels)
        iof = self.loss_config.ignore_iof
        if self._ignore is not None and iof:
            labels = [ignore_background(lab, p, ign, iof) for lab, p, ign in zip(labels, proposals, self._ignore)]
        return matched_idxs, labels

    def _soft_targets(self, labels: list[torch.Tensor], matched_idxs: list[torch.Tensor],
                      targets: list[dict[str, torch.Tensor]], num_classes: int) -> torch.Tensor | None:
        if not any("class_probs" in t for t in targets):
            return None
        rows = []
        for lab, mi, t in zip(labels, matched_idxs, targets):
            q = F.one_hot(lab.clamp_min(0), num_classes).to(torch.float32)
            cp = t.get("class_probs")
            if cp is not None and cp.shape[0] > 0:
                pos = lab > 0
                q[pos] = cp[mi[pos]].to(torch.float32)
            rows.append(q)
        return torch.cat(rows, 0)

    def _triplet(self, box_features: torch.Tensor, labels: list[torch.Tensor], matched_idxs: list[torch.Tensor],
                 targets: list[dict[str, torch.Tensor]]) -> tuple[torch.Tensor, int]:
        cfg = self.loss_config
        sel_rows, sel_ids, sel_groups = [], [], []
        offset = 0
        for img, (lab, mi, t) in enumerate(zip(labels, matched_idxs, targets)):
            ids_t = t.get("instance_ids")
            if ids_t is not None and ids_t.numel() > 0:
                pos = torch.where(lab > 0)[0]
                ids = ids_t[mi[pos]]
                ok = ids >= 0
                pos, ids = pos[ok], ids[ok]
                if pos.numel():
                    perm = torch.randperm(pos.numel(), device=pos.device)
                    pos, ids = pos[perm], ids[perm]
                    order = torch.sort(ids, stable=True).indices
                    pos, ids = pos[order], ids[order]
                    first = torch.ones_like(ids, dtype=torch.bool)
                    first[1:] = ids[1:] != ids[:-1]
                    start = torch.cummax(torch.where(first, torch.arange(ids.numel(), device=ids.device), 0), 0).values
                    rank = torch.arange(ids.numel(), device=ids.device) - start
                    keep = rank < cfg.triplet_per_instance
                    sel_rows.append(pos[keep] + offset)
                    sel_ids.append(ids[keep])
                    sel_groups.append(torch.full_like(ids[keep], img))
            offset += lab.numel()
        if not sel_rows or self.embed_head is None:
            zero = box_features.sum() * 0.0
            if self.embed_head is not None:
                zero = zero + sum(p.sum() for p in self.embed_head.parameters()) * 0.0
            return zero, 0
        rows = torch.cat(sel_rows)
        emb = F.normalize(self.embed_head(box_features[rows].float()), dim=1)
        loss, n = batch_hard_triplet_loss(emb, torch.cat(sel_ids), torch.cat(sel_groups), cfg.triplet_margin)
        return loss, n

    # ------------------------------------------------------------------ forward
    def forward(
        self,
        features: dict[str, torch.Tensor],
        proposals: list[torch.Tensor],
        image_shapes: list[tuple[int, int]],
        targets: Optional[list[dict[str, torch.Tensor]]] = None,
    ) -> tuple[list[dict[str, torch.Tensor]], dict[str, torch.Tensor]]:
        if targets is not None:
            for t in targets:
                if t["boxes"].dtype not in (torch.float, torch.double, torch.half):
                    raise TypeError(f"target boxes must of float type, instead got {t['boxes'].dtype}")
                if t["labels"].dtype != torch.int64:
                    raise TypeError(f"target labels must of int64 type, instead got {t['labels'].dtype}")

        if self.training:
            if targets is None:
                raise ValueError("targets cannot be None in training")
            proposals, matched_idxs, labels, regression_targets = self.select_training_samples(proposals, targets)
        else:
            labels, regression_targets, matched_idxs = None, None, None

        box_features = self.box_roi_pool(features, proposals, image_shapes)
        box_features = self.box_head(box_features)
        # The predictor runs in float32 even under bf16 autocast: bf16 box deltas would quantise
        # box coordinates to ~1 px and the probability rows to 3 significant digits.
        with torch.autocast(box_features.device.type, enabled=False):
            box_features = box_features.float()
            class_logits, box_regression = self.box_predictor(box_features)

        result: list[dict[str, torch.Tensor]] = []
        losses: dict[str, torch.Tensor] = {}
        if self.training:
            assert labels is not None and regression_targets is not None and matched_idxs is not None and targets is not None
            cfg = self.loss_config
            hard = torch.cat(labels, 0)
            soft = self._soft_targets(labels, matched_idxs, targets, class_logits.shape[-1]) if cfg.use_soft else None
            alpha = cfg.soft_alpha if cfg.use_soft else 0.0
            loss_cls, ce_hard, ce_soft = mixed_classification_loss(class_logits, hard, soft, alpha)
            loss_box = _box_regression_loss(box_regression, hard, torch.cat(regression_targets, 0))
            losses = {"loss_classifier": loss_cls, "loss_box_reg": loss_box}
            terms = {"loss_cls_hard": float(ce_hard.detach()), "loss_cls_soft": float(ce_soft.detach())}
            if cfg.distill_weight > 0 and self.teacher is not None:
                distill = background_distillation(class_logits, hard, self.teacher.class_probs(proposals, image_shapes))
                losses["loss_distill"] = cfg.distill_weight * distill
                terms["loss_distill_kl"] = float(distill.detach())
            if cfg.use_triplet:
                trip, n_anchor = self._triplet(box_features, labels, matched_idxs, targets)
                losses["loss_triplet"] = cfg.triplet_weight * trip
                terms.update(loss_triplet=float(trip.detach()), triplet_anchors=float(n_anchor))
            self.last_terms = terms
        else:
            boxes, scores, labs, index, probs = self.postprocess_with_index(class_logits, box_regression, proposals, image_shapes)
            feats = box_features.split([p.shape[0] for p in proposals], 0)
            for i in range(len(boxes)):
                result.append({
                    "boxes": boxes[i], "labels": labs[i], "scores": scores[i],
                    "class_probs": probs[i][index[i]].float(), "features": feats[i][index[i]].float(),
                    "proposal_index": index[i],
                })

        if self.has_mask():
            if self.training:
                assert labels is not None and matched_idxs is not None and targets is not None
                mask_proposals, pos_matched_idxs = [], []
                for img_id in range(len(proposals)):
                    pos = torch.where(labels[img_id] > 0)[0]
                    mask_proposals.append(proposals[img_id][pos])
                    pos_matched_idxs.append(matched_idxs[img_id][pos])
            else:
                mask_proposals = [p["boxes"] for p in result]
                pos_matched_idxs = None
            mask_features = self.mask_roi_pool(features, mask_proposals, image_shapes)
            mask_features = self.mask_head(mask_features)
            mask_logits = self.mask_predictor(mask_features)
            if self.training:
                assert targets is not None and pos_matched_idxs is not None
                gt_masks = [t["masks"] for t in targets]
                gt_labels = [t["labels"] for t in targets]
                losses["loss_mask"] = maskrcnn_loss(mask_logits, mask_proposals, gt_masks, gt_labels, pos_matched_idxs)
            else:
                for mask_prob, r in zip(maskrcnn_inference(mask_logits, [r["labels"] for r in result]), result):
                    r["masks"] = mask_prob
        return result, losses


def _box_regression_loss(box_regression: torch.Tensor, labels: torch.Tensor, regression_targets: torch.Tensor) -> torch.Tensor:
    """The box term of torchvision's ``fastrcnn_loss`` (smooth L1, beta 1/9, sum / #sampled)."""
    pos = torch.where(labels > 0)[0]
    n = box_regression.shape[0]
    box_regression = box_regression.reshape(n, box_regression.size(-1) // 4, 4)
    loss = F.smooth_l1_loss(box_regression[pos, labels[pos]], regression_targets[pos], beta=1 / 9, reduction="sum")
    return loss / max(labels.numel(), 1)
