"""``seal``: SEAL's perception module, the baseline with 3D-consistent hard labels."""

from __future__ import annotations

from lookaround_cli.labeling.methods.base import FinetuneLosses, MapMethod


class Seal(MapMethod):
    """The same masks, boxes, classes and instance ids as ``reconciliation``, ``class_probs`` one-hot
    on the voxel class (no soft targets); fine-tuned with the standard losses only (no triplet)."""

    name = "seal"
    help = "the same 3D-consistent labels, one-hot (SEAL's perception)"
    soft_targets = False
    losses = FinetuneLosses(soft_targets=False, triplet=False)
