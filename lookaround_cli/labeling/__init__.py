"""Pseudo-labels from the semantic voxel map: ``reconciliation`` (ours), ``seal`` and ``self-training``.

Public API:

- :class:`LabelConfig`, :func:`load_label_config`: the typed configuration (defaults = paper).
- :func:`run_label`: the whole ``lookaround label`` step on a dataset (returns a :class:`LabelResult`).
- :mod:`.methods`: the labelling methods as objects (:class:`LabelMethod`), by name in its registry.
- :class:`RenderSet`, :func:`project_frame`: project a map's instances into one frame with the
  occlusion test (the building blocks, for online use).
- :func:`label_image_rles`: COCO RLEs of every instance of a label image at once.

The names load on first use, so that ``lookaround_cli.labeling.methods`` (which the CLI reads for its
``--method`` help at start-up) comes without the pipeline's imports.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from lookaround_cli.labeling.config import METHODS, LabelConfig, load_label_config
    from lookaround_cli.labeling.methods import LabelMethod, get_method, method_names
    from lookaround_cli.labeling.pipeline import LabelResult, default_artefacts_dir, load_labels, run_label
    from lookaround_cli.labeling.projection import FrameProjection, RenderSet, VoxelLookup, project_frame
    from lookaround_cli.labeling.rle import label_image_rles

_WHERE = {
    "METHODS": "config", "LabelConfig": "config", "load_label_config": "config",
    "LabelMethod": "methods", "get_method": "methods", "method_names": "methods",
    "LabelResult": "pipeline", "default_artefacts_dir": "pipeline", "load_labels": "pipeline", "run_label": "pipeline",
    "FrameProjection": "projection", "RenderSet": "projection", "VoxelLookup": "projection", "project_frame": "projection",
    "label_image_rles": "rle",
}


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)


__all__ = ["METHODS", "FrameProjection", "LabelConfig", "LabelMethod", "LabelResult", "RenderSet",
           "VoxelLookup", "default_artefacts_dir", "get_method", "label_image_rles", "load_label_config", "load_labels",
           "method_names", "project_frame", "run_label"]
