"""The detector: model builders, class maps, probability/feature-aware ROI heads, inference and its
cache, the detection sources of a dataset (cache, ``gt``, ``gt-noisy``), Disagreement Reconciliation
losses, and the fine-tuning engine.

Public API (imported lazily, so that ``import lookaround_cli.detection.cache`` stays torch-free)::

    ModelConfig, InferenceConfig, LossConfig, compact_config, default_config   (config)
    build_detector                                                             (models)
    ClassMap                                                                   (class_map)
    load_weights, build_from_weights, save_checkpoint, model_payload           (checkpoint)
    Detector                                                                   (inference)
    run_detection, load_detections, DetectionCache                             (cache)
    TrainConfig, train                                                         (engine)
    LabelSource, AugmentConfig                                                 (train_data)
    open_source, GroundTruth, DetectionSource                                  (sources)
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ModelConfig": "config", "InferenceConfig": "config", "LossConfig": "config", "compact_config": "config",
    "default_config": "config", "build_detector": "models", "ClassMap": "class_map", "load_weights": "checkpoint",
    "build_from_weights": "checkpoint", "save_checkpoint": "checkpoint", "model_payload": "checkpoint",
    "Detector": "inference", "run_detection": "cache", "load_detections": "cache", "DetectionCache": "cache",
    "TrainConfig": "engine", "train": "engine", "LabelSource": "train_data", "AugmentConfig": "train_data",
    "open_source": "sources", "GroundTruth": "sources", "DetectionSource": "sources",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"lookaround_cli.detection.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'lookaround_cli.detection' has no attribute {name!r}")
