"""Disagreement Reconciliation losses: soft/hard mixed classification and batch-hard triplet.

The classification loss is ``(1 - alpha) * CE(hard) + alpha * CE(soft)`` computed on the
logits once (log-softmax), *not* the reference code's sum of two losses with softmax applied
twice.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def soft_cross_entropy(logits: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Cross-entropy against probability targets, averaged over rows.

    Args:
        logits: (N, C) raw scores.
        targets: (N, C) probability rows (each non-negative, summing to 1).

    Returns:
        Scalar ``mean_n( -sum_c targets[n, c] * log_softmax(logits)[n, c] )``; 0 (connected to
        ``logits``) when N = 0.
    """
    if logits.shape[0] == 0:
        return logits.sum() * 0.0
    logp = F.log_softmax(logits.float(), dim=-1)
    return -(targets.to(logp.dtype) * logp).sum(dim=-1).mean()


def mixed_classification_loss(logits: torch.Tensor, hard: torch.Tensor, soft: torch.Tensor | None,
                              alpha: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(1 - alpha) * CE(hard) + alpha * CE(soft)``.

    Args:
        logits: (N, K+1) class logits of the sampled proposals.
        hard: (N,) int64 hard labels in ``0..K`` (0 = background).
        soft: (N, K+1) soft targets, or None (then the soft term is CE against one-hot ``hard``,
            which equals the hard term).
        alpha: weight of the soft term in [0, 1].

    Returns:
        ``(loss, ce_hard, ce_soft)``: the mixed loss and its two terms.
    """
    if logits.shape[0] == 0:
        z = logits.sum() * 0.0
        return z, z, z
    ce_hard = F.cross_entropy(logits.float(), hard)
    if soft is None:
        ce_soft = ce_hard
    else:
        ce_soft = soft_cross_entropy(logits, soft)
    return (1.0 - alpha) * ce_hard + alpha * ce_soft, ce_hard, ce_soft


def batch_hard_triplet_loss(embeddings: torch.Tensor, ids: torch.Tensor, groups: torch.Tensor,
                            margin: float) -> tuple[torch.Tensor, int]:
    """Batch-hard triplet loss (Hermans et al. 2017) with Euclidean distances.

    For each anchor ``a``: the hardest positive is the farthest sample with the same id in a
    *different* group (image); the hardest negative is the nearest sample with another id (any
    group). Loss per anchor: ``max(0, d(a, p) - d(a, n) + margin)``; anchors without a positive or
    without a negative are skipped.

    Args:
        embeddings: (N, D) embeddings (the caller L2-normalises them).
        ids: (N,) int64 instance ids (>= 0).
        groups: (N,) int64 image index of each sample within the batch.
        margin: triplet margin (paper: 0.3).

    Returns:
        ``(loss, n_anchors)``: the mean over valid anchors (0, still connected to ``embeddings``,
        when there are none) and the number of valid anchors.
    """
    n = embeddings.shape[0]
    if n < 2:
        return embeddings.sum() * 0.0, 0
    e = embeddings.float()
    sq = (e * e).sum(dim=1)
    d2 = sq[:, None] + sq[None, :] - 2.0 * (e @ e.t())
    dist = torch.sqrt(d2.clamp_min(1e-12))
    same_id = ids[:, None] == ids[None, :]
    same_group = groups[:, None] == groups[None, :]
    pos = same_id & ~same_group
    neg = ~same_id
    valid = pos.any(dim=1) & neg.any(dim=1)
    if not bool(valid.any()):
        return embeddings.sum() * 0.0, 0
    hardest_pos = torch.where(pos, dist, torch.full_like(dist, -1.0)).max(dim=1).values
    hardest_neg = torch.where(neg, dist, torch.full_like(dist, float("inf"))).min(dim=1).values
    per_anchor = F.relu(hardest_pos - hardest_neg + margin)
    return per_anchor[valid].mean(), int(valid.sum())
