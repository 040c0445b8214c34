"""``reconciliation`` (ours, the paper's Disagreement Reconciliation): 3D-consistent labels with soft targets."""

from __future__ import annotations

from lookaround_cli.labeling.methods.base import FinetuneLosses, MapMethod


class Reconciliation(MapMethod):
    """Every map instance in every frame; ``class_probs`` = its consistent probabilities (the soft
    target); fine-tuned with the soft-target mix and the cross-view triplet loss."""

    name = "reconciliation"
    help = "3D-consistent labels with soft targets (ours)"
    soft_targets = True
    losses = FinetuneLosses(soft_targets=True, triplet=True)
