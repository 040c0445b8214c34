"""Configuration of the semantic voxel map, instances and disagreement (DESIGN.md "The method").

Every default is the paper's (or its reference code's) value where one exists; the others are our
choices and say so.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal

ClassRule = Literal["max", "mean"]
Weighting = Literal["detection", "point"]


@dataclass(frozen=True)
class MapConfig:
    """Parameters of back-projection, voxelisation, instance extraction and top-down maps.

    Attributes:
        voxel_size: voxel edge (m). Paper: 0.05. Voxel ``(i, j, k)`` covers
            ``[i, i + 1) * voxel_size`` on each world axis; its centre is ``(i + 0.5) * voxel_size``.
        erosion_kernel: side (px) of the square kernel each mask is eroded with before
            back-projection (reference code: 7x7). 1 or 0 disables erosion. Image borders do not
            erode (OpenCV's default border for erosion).
        depth_min: nearest depth kept (m). Paper: 0.5.
        depth_max: farthest depth kept (m). Paper: 10.
        outlier_mad_k: per-mask depth outlier rejection (our choice, the paper only says outliers
            are dropped): a point of a mask is kept when
            ``|z - median(z)| <= max(outlier_mad_k * 1.4826 * MAD(z), outlier_min_band)``, where
            ``MAD`` is the median absolute deviation of the mask's depths (1.4826 * MAD estimates
            the standard deviation of Gaussian depths). Both medians are upper medians of a
            regular subsample of about 4096 of the mask's pixels. It removes mask pixels that
            bleed onto the background or foreground. ``None`` disables the rejection.
        outlier_min_band: the smallest accepted half-band (m), so that frontal flat objects
            (MAD near 0) keep their sensor noise. Our choice: 0.10.
        min_mask_points: masks with fewer valid points after erosion and rejection are skipped
            (our choice: 1, i.e. keep everything).
        weighting: what one observation of a voxel is. ``"detection"`` (default, our choice):
            each detection that hits a voxel adds its class-probability vector once, however many
            of its pixels fall in the voxel, so near views do not outweigh far ones by the square
            of the distance. ``"point"``: every back-projected pixel adds its detection's vector
            (the reference code's per-point accumulation).
        class_rule: voxel class. ``"max"`` (paper): the class with the highest probability among
            all predictions that hit the voxel (argmax of the per-class maximum). ``"mean"``:
            argmax of the mean probability vector.
        rule_includes_background: whether the background entry may win the class rule. Default
            False: the voxel takes the best *object* class (a detection is a claim that something
            is there); a voxel is background only when no prediction gave an object class any
            probability. True lets background win, which drops voxels of low-confidence detections.
        min_instance_voxels: connected components with fewer voxels are dropped (our choice: 10
            voxels, i.e. 1.25 litres at 5 cm).
        max_dense_cells: instance extraction runs ``cc3d`` on a dense grid over the bounding box
            of the labelled voxels when it has at most this many cells (64 Mi cells is 64 MiB of
            labels plus 256 MiB of component ids); larger maps (e.g. several disjoint episodes in
            one world frame) use an equivalent sparse-graph labelling with the same result.
        topdown_cell: cell edge (m) of the top-down maps. Default 0.05.
    """

    voxel_size: float = 0.05
    erosion_kernel: int = 7
    depth_min: float = 0.5
    depth_max: float = 10.0
    outlier_mad_k: float | None = 3.0
    outlier_min_band: float = 0.10
    min_mask_points: int = 1
    weighting: Weighting = "detection"
    class_rule: ClassRule = "max"
    rule_includes_background: bool = False
    min_instance_voxels: int = 10
    max_dense_cells: int = 64 * 2**20
    topdown_cell: float = 0.05

    def __post_init__(self) -> None:
        if not self.voxel_size > 0:
            raise ValueError(f"voxel_size must be > 0 m, got {self.voxel_size}")
        if self.erosion_kernel < 0:
            raise ValueError(f"erosion_kernel must be >= 0 px, got {self.erosion_kernel}")
        if not 0 <= self.depth_min < self.depth_max:
            raise ValueError(f"need 0 <= depth_min < depth_max, got {self.depth_min}, {self.depth_max}")
        if self.outlier_mad_k is not None and not self.outlier_mad_k > 0:
            raise ValueError(f"outlier_mad_k must be > 0 or None, got {self.outlier_mad_k}")
        if self.outlier_min_band < 0:
            raise ValueError(f"outlier_min_band must be >= 0 m, got {self.outlier_min_band}")
        if self.weighting not in ("detection", "point"):
            raise ValueError(f"weighting must be 'detection' or 'point', got {self.weighting!r}")
        if self.class_rule not in ("max", "mean"):
            raise ValueError(f"class_rule must be 'max' or 'mean', got {self.class_rule!r}")
        if self.min_instance_voxels < 1:
            raise ValueError(f"min_instance_voxels must be >= 1, got {self.min_instance_voxels}")
        if not self.topdown_cell > 0:
            raise ValueError(f"topdown_cell must be > 0 m, got {self.topdown_cell}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict of all fields."""
        return asdict(self)
