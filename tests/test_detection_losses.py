"""Disagreement Reconciliation losses on hand-made inputs."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from lookaround_cli.detection.losses import batch_hard_triplet_loss, mixed_classification_loss, soft_cross_entropy

torch.set_num_threads(1)


def test_soft_loss_equals_hard_ce_for_one_hot_targets():
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(9, 7, generator=g)
    hard = torch.tensor([0, 1, 2, 3, 4, 5, 6, 0, 3])
    one_hot = F.one_hot(hard, 7).float()
    ce = F.cross_entropy(logits, hard)
    torch.testing.assert_close(soft_cross_entropy(logits, one_hot), ce, atol=1e-6, rtol=0)
    for alpha in (0.0, 0.3, 0.7, 1.0):
        loss, h, s = mixed_classification_loss(logits, hard, one_hot, alpha)
        torch.testing.assert_close(loss, ce, atol=1e-6, rtol=0)


def test_mixed_loss_is_the_convex_combination_not_a_double_softmax():
    logits = torch.tensor([[2.0, 0.5, -1.0], [0.0, 1.0, 3.0]])
    hard = torch.tensor([0, 2])
    soft = torch.tensor([[0.6, 0.3, 0.1], [0.1, 0.2, 0.7]])
    logp = torch.log_softmax(logits, 1)
    ce_h = -(logp[0, 0] + logp[1, 2]) / 2
    ce_s = -(soft * logp).sum(1).mean()
    loss, h, s = mixed_classification_loss(logits, hard, soft, 0.7)
    torch.testing.assert_close(loss, 0.3 * ce_h + 0.7 * ce_s)
    torch.testing.assert_close(h, ce_h)
    torch.testing.assert_close(s, ce_s)


def test_batch_hard_triplet_hand_computed():
    e = torch.tensor([[1.0, 0.0], [0.6, 0.8], [0.0, 1.0], [0.8, 0.6]], requires_grad=True)
    ids = torch.tensor([1, 1, 2, 2])
    imgs = torch.tensor([0, 1, 0, 1])
    loss, n = batch_hard_triplet_loss(e, ids, imgs, margin=0.3)
    # anchors 0 and 2: d_ap = sqrt(.8), d_an = sqrt(.4); anchors 1 and 3: d_ap = sqrt(.8), d_an = sqrt(.08)
    want = math.sqrt(0.8) + 0.3 - (math.sqrt(0.4) + math.sqrt(0.08)) / 2
    assert n == 4
    assert abs(float(loss.detach()) - want) < 1e-6
    loss.backward()
    assert torch.isfinite(e.grad).all() and e.grad.abs().sum() > 0


def test_triplet_positives_must_be_in_another_image():
    e = torch.tensor([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]], requires_grad=True)
    ids = torch.tensor([1, 1, 2])
    imgs = torch.tensor([0, 0, 1])
    loss, n = batch_hard_triplet_loss(e, ids, imgs, margin=0.3)
    assert n == 0 and float(loss) == 0.0
    loss.backward()  # still part of the graph
    assert e.grad is not None


def test_triplet_margin_satisfied_gives_zero():
    e = torch.tensor([[1.0, 0.0], [0.99, 0.141], [-1.0, 0.0], [-0.99, 0.141]])
    loss, n = batch_hard_triplet_loss(e, torch.tensor([1, 1, 2, 2]), torch.tensor([0, 1, 0, 1]), margin=0.3)
    assert n == 4 and float(loss) == 0.0
