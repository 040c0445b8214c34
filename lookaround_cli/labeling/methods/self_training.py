"""``self-training``: the detector's own detections above a score threshold, no map."""

from __future__ import annotations

from lookaround_cli.labeling.methods.base import DetectionMethod, FinetuneLosses


class SelfTraining(DetectionMethod):
    """One label per detection scoring ``self_training_threshold`` or more, ``class_probs`` one-hot
    and a fresh ``instance_id`` each (no soft targets, no cross-view positives)."""

    name = "self-training"
    help = "the detector's own detections above a threshold, no map"
    losses = FinetuneLosses(soft_targets=False, triplet=False)
