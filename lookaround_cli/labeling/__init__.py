"""Pseudo-labels from the semantic voxel map: ``reconciliation`` (ours), ``seal`` and ``self-training``.

Public API:

- :class:`LabelConfig`, :func:`load_label_config`: the typed configuration (defaults = paper).
- :func:`run_label`: the whole ``lookaround label`` step on a dataset (returns a :class:`LabelResult`).
- :class:`RenderSet`, :func:`project_frame`: project a map's instances into one frame with the
  occlusion test (the building blocks, for online use).
- :func:`open_source`, :class:`GroundTruth`: detection sources (``gt``, ``gt-noisy[:SEED]``, a cache).
- :func:`label_image_rles`: COCO RLEs of every instance of a label image at once.
"""

from lookaround_cli.labeling.config import METHODS, LabelConfig, load_label_config
from lookaround_cli.labeling.pipeline import LabelResult, default_artefacts_dir, load_labels, run_label
from lookaround_cli.labeling.projection import FrameProjection, RenderSet, VoxelLookup, project_frame
from lookaround_cli.labeling.rle import label_image_rles
from lookaround_cli.labeling.sources import GroundTruth, open_source

__all__ = ["METHODS", "FrameProjection", "GroundTruth", "LabelConfig", "LabelResult", "RenderSet", "VoxelLookup",
           "default_artefacts_dir", "label_image_rles", "load_label_config", "load_labels", "open_source", "project_frame",
           "run_label"]
