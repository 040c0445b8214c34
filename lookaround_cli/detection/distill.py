"""Keeping the starting detector's opinion where the labels have none (background distillation).

Pseudo-labels contain only what the labeller was sure of. Fine-tuned on them, a detector learns
every other proposal as background, and the classes the labels rarely contain are unlearnt: their
scores fall under the detection threshold everywhere (measured in Table I: the off-the-shelf
detector's beds and dining tables, which its pseudo-labels never contain, lost most of their
AP in every label-free cell). With a ``distill_weight`` beta > 0, each sampled *background*
proposal also gets a KL term towards the class distribution the starting detector (the teacher,
frozen) gives the same proposal::

    loss_distill = beta * sum_{background proposals} KL(p_teacher || p_student) / #sampled proposals

Together with the background cross-entropy its optimum is ``(onehot(bg) + beta * p_teacher) /
(1 + beta)``: background stays the most likely class, the other classes keep their relative order,
and a class the labels never mention is scaled down instead of erased. Positives are untouched.
This is learning-without-forgetting's distillation (Li and Hoiem 2016; Shmelkov et al. 2017 for
detectors) restricted to background proposals; our addition, not the paper's.

The teacher runs on the same transformed images as the student (a forward pre-hook on the
student's backbone computes its features) and on the student's sampled proposals; it is held
outside the module tree, so checkpoints and state dicts are unchanged.
"""

from __future__ import annotations

import copy
from typing import Any, cast

import torch
import torch.nn.functional as F
from torch import nn


class Teacher:
    """A frozen copy of a detector, attached to a student's box head.

    Args:
        model: the detector to copy (its current weights are the teacher's).
    """

    def __init__(self, model: nn.Module) -> None:
        # Any: a torchvision detector, whose submodules (backbone, roi_heads) nn.Module cannot type
        self.model: Any = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.features: dict[str, torch.Tensor] | None = None
        self._handle: Any = None
        self._heads: Any = None

    def attach(self, student: nn.Module) -> "Teacher":
        """Compute the teacher's features whenever the student's backbone runs in training."""
        def hook(module: nn.Module, args: tuple) -> None:
            if module.training:
                with torch.no_grad():
                    self.features = self.model.backbone(args[0])
            else:
                self.features = None

        self.detach()
        self._handle = cast(nn.Module, student.backbone).register_forward_pre_hook(hook)
        self._heads = student.roi_heads
        self._heads.teacher = self
        return self

    def detach(self) -> None:
        """Remove the hook and the student's reference (the student is a plain detector again)."""
        if self._handle is not None:
            self._handle.remove()
            self._handle = None
        if self._heads is not None:
            self._heads.teacher = None
            self._heads = None
        self.features = None

    def to(self, device: torch.device | str) -> "Teacher":
        self.model.to(device)
        return self

    @torch.no_grad()
    def class_probs(self, proposals: list[torch.Tensor], image_shapes: list[tuple[int, int]]) -> torch.Tensor:
        """(sum N_i, K+1) the teacher's softmax rows for the proposals of the last training forward.

        Raises:
            RuntimeError: no features (the student's backbone has not run in training mode).
        """
        if self.features is None:
            raise RuntimeError("teacher: no features for this forward (is the student in training mode?)")
        rh = self.model.roi_heads
        f = rh.box_head(rh.box_roi_pool(self.features, proposals, image_shapes))
        with torch.autocast(f.device.type, enabled=False):
            logits, _ = rh.box_predictor(f.float())
        return F.softmax(logits.float(), dim=-1)

    def __deepcopy__(self, memo: dict) -> None:
        # a copied student (e.g. the best-epoch snapshot) does not carry the teacher along
        return None


def background_distillation(logits: torch.Tensor, hard: torch.Tensor, teacher_probs: torch.Tensor) -> torch.Tensor:
    """``sum_{hard == 0} KL(teacher || softmax(logits)) / N`` over the N sampled proposals.

    Args:
        logits: (N, K+1) the student's class logits.
        hard: (N,) labels (0 = background).
        teacher_probs: (N, K+1) the teacher's probabilities.

    Returns:
        Scalar (0, connected to ``logits``, when no proposal is background).
    """
    bg = hard == 0
    if logits.shape[0] == 0 or not bool(bg.any()):
        return logits.sum() * 0.0
    logp = F.log_softmax(logits[bg].float(), dim=-1)
    t = teacher_probs[bg].float()
    kl = (t * (torch.log(t.clamp_min(1e-12)) - logp)).sum(dim=-1)
    return kl.sum() / logits.shape[0]
