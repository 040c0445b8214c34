"""What a labelling method is (:class:`LabelMethod`) and the two kinds the pipeline runs.

:func:`lookaround_cli.labeling.pipeline.run_label` asks the method of ``LabelConfig.method`` (from
:mod:`lookaround_cli.labeling.methods.registry`) everything that differs between methods: whether it
builds the voxel map, which score threshold its detections must pass, how it turns a frame into
COCO annotations and which fine-tuning losses its labels are meant for (``lookaround bench``
fine-tunes each column with those). Everything else (map pass, view-support filter, projection,
ignore regions, summary, artefacts) is shared.

Most methods derive from :class:`MapMethod` (3D-consistent labels projected from the map's
instances) or :class:`DetectionMethod` (the frame's own detections, no map) and set a few class
attributes; see ``docs/label.md`` "Adding a labelling method".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:  # runtime imports stay lazy: the CLI imports the registry for its help text
    from lookaround_cli.core.detections import FrameDetections
    from lookaround_cli.labeling.config import LabelConfig
    from lookaround_cli.labeling.projection import FrameProjection
    from lookaround_cli.mapping.instances import Instances


@dataclass(frozen=True)
class FinetuneLosses:
    """The fine-tuning losses a method's labels are made for (beyond the standard Mask R-CNN ones).

    Attributes:
        soft_targets: classification mixes the hard label with the label's ``class_probs``
            (``(1 - alpha) * CE(hard) + alpha * CE(soft)``; fine-tuning's ``use_soft``).
        triplet: the batch-hard triplet loss over proposals matched to the same ``instance_id``
            in different images (fine-tuning's ``use_triplet``).
    """

    soft_targets: bool = False
    triplet: bool = False


@runtime_checkable
class LabelMethod(Protocol):
    """A pseudo-labelling method, as :func:`~lookaround_cli.labeling.pipeline.run_label` uses it.

    Implemented by the classes of :mod:`lookaround_cli.labeling.methods` (one file each) and
    listed in :mod:`lookaround_cli.labeling.methods.registry`. A method of either kind also has
    that kind's annotation hook: a map method (``uses_map``) is a :class:`MapLabelMethod`, any
    other a :class:`DetectionLabelMethod` (the registry refuses a method without its hook).

    Attributes:
        name: the ``LabelConfig.method`` / ``--method`` value.
        help: one line for the CLI help and the docs.
        uses_map: whether the method builds the voxel map (then
            :meth:`MapLabelMethod.annotate_projection` is called for every frame), else
            :meth:`DetectionLabelMethod.annotate_detections` is.
        soft_targets: whether its ``class_probs`` are soft targets (recorded as
            ``info.soft_targets`` in the label file).
        losses: the fine-tuning losses its labels imply.
    """

    name: str
    help: str
    uses_map: bool
    soft_targets: bool
    losses: FinetuneLosses

    def score_threshold(self, config: LabelConfig) -> float:
        """Detections scoring lower take no part in the labels (below it: ignore-region candidates)."""
        ...


@runtime_checkable
class MapLabelMethod(LabelMethod, Protocol):
    """A method that builds the voxel map and labels each frame from its instances projected into it."""

    def annotate_projection(self, proj: FrameProjection, instances: Instances, instance_ids: Any, image_id: int,
                            first_ann_id: int) -> list[dict[str, Any]]:
        """A map method's annotations of one frame, from the map's instances projected into it.

        Args:
            proj: the frame's projection (masks, boxes, areas of the visible instances).
            instances: the group's instances (classes, consistent probabilities).
            instance_ids: (U,) int64 dataset-wide ids of ``instances``.
            image_id: the frame's COCO image id.
            first_ann_id: id of the first annotation (then consecutive).
        """
        ...


@runtime_checkable
class DetectionLabelMethod(LabelMethod, Protocol):
    """A method without map: each frame labelled from its own detections."""

    def annotate_detections(self, dets: FrameDetections, threshold: float, image_id: int, first_ann_id: int,
                            first_instance_id: int) -> list[dict[str, Any]]:
        """A method without map: the annotations of one frame from its detections.

        Args:
            dets: the frame's detections (all of them; ``threshold`` is :meth:`score_threshold`).
            threshold: the score threshold.
            image_id: the frame's COCO image id.
            first_ann_id: id of the first annotation (then consecutive).
            first_instance_id: ``instance_id`` of the first annotation (ids must stay unique in
                the dataset; the pipeline advances by the number of annotations returned).
        """
        ...


class _MethodBase:
    """What both kinds share: the traits' defaults."""

    name: str
    help: str
    uses_map: bool = False
    soft_targets: bool = False
    losses: FinetuneLosses = FinetuneLosses()


class MapMethod(_MethodBase):
    """Base of the map methods: every instance projected into every frame (DESIGN.md "Pseudo-labels").

    Subclasses set :attr:`name`, :attr:`help`, :attr:`soft_targets` (``class_probs`` = the
    instance's consistent probabilities, else one-hot on its class) and :attr:`losses`.
    """

    uses_map = True

    def score_threshold(self, config: LabelConfig) -> float:
        """``map_score_threshold``: the detections that go into the map."""
        return config.map_score_threshold

    def annotate_projection(self, proj: FrameProjection, instances: Instances, instance_ids: Any, image_id: int,
                            first_ann_id: int) -> list[dict[str, Any]]:
        """See :meth:`MapLabelMethod.annotate_projection` (:func:`~lookaround_cli.labeling.annotate.projection_annotations`)."""
        from lookaround_cli.labeling.annotate import projection_annotations

        return projection_annotations(proj, instances.classes, instances.mean_probs, instance_ids, image_id,
                                      first_ann_id, self.soft_targets)


class DetectionMethod(_MethodBase):
    """Base of the methods without map: the frame's detections above a threshold, one-hot, one id each.

    Subclasses set :attr:`name` and :attr:`help`, and may override :meth:`score_threshold` and
    :meth:`annotate_detections`.
    """

    def score_threshold(self, config: LabelConfig) -> float:
        """``self_training_threshold``."""
        return config.self_training_threshold

    def annotate_detections(self, dets: FrameDetections, threshold: float, image_id: int, first_ann_id: int,
                            first_instance_id: int) -> list[dict[str, Any]]:
        """See :meth:`DetectionLabelMethod.annotate_detections` (:func:`~lookaround_cli.labeling.annotate.detection_annotations`)."""
        from lookaround_cli.labeling.annotate import detection_annotations

        return detection_annotations(dets, threshold, image_id, first_ann_id, first_instance_id)
