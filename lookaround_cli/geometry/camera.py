"""Pinhole camera model (OpenCV pixel-centre convention) and back-projection."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels; pixel (u, v) integer coordinates are pixel centres.

    Attributes:
        fx, fy: focal lengths (px).
        cx, cy: principal point (px).
        width, height: image size (px).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def validate(self, where: str = "intrinsics") -> "Intrinsics":
        """Check the values are finite and positive.

        Raises:
            ValueError: naming ``where`` when a value is NaN, zero or negative.
        """
        vals = (self.fx, self.fy, self.cx, self.cy)
        if not all(math.isfinite(v) for v in vals) or self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"{where}: invalid intrinsics fx={self.fx} fy={self.fy} cx={self.cx} cy={self.cy}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"{where}: invalid image size {self.width}x{self.height}")
        return self

    @property
    def K(self) -> np.ndarray:
        """(3, 3) camera matrix."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @staticmethod
    def from_K(K: np.ndarray | list[float], width: int, height: int) -> "Intrinsics":
        """Build from a 3x3 matrix (or 9 row-major floats)."""
        K = np.asarray(K, dtype=np.float64).reshape(3, 3)
        return Intrinsics(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(width), int(height))

    @staticmethod
    def from_hfov(hfov_rad: float, width: int, height: int) -> "Intrinsics":
        """Square-pixel intrinsics for a horizontal field of view (rad), centred principal point."""
        f = (width / 2.0) / math.tan(hfov_rad / 2.0)
        return Intrinsics(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height)

    def scaled(self, sx: float, sy: float) -> "Intrinsics":
        """Intrinsics of the image resized by factors ``sx``, ``sy`` (pixel-centre aware)."""
        return Intrinsics(
            self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5,
            int(round(self.width * sx)), int(round(self.height * sy)),
        )

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> "Intrinsics":
        return Intrinsics(float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]), int(d["width"]), int(d["height"]))


def backproject(depth_m: np.ndarray, intr: Intrinsics, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Back-project valid depth pixels into camera-frame points.

    Args:
        depth_m: (H, W) float32 depth in metres; 0 or NaN is invalid.
        intr: intrinsics of the depth image.
        mask: optional (H, W) bool mask of pixels to use.

    Returns:
        points: (N, 3) float32 points in the OpenCV optical camera frame (m).
        pixel_index: (N,) int64 flat pixel indices ``v * W + u`` of those points.
    """
    valid = np.isfinite(depth_m) & (depth_m > 0)
    if mask is not None:
        valid &= mask
    idx = np.flatnonzero(valid)
    v, u = np.divmod(idx, depth_m.shape[1])
    z = depth_m.reshape(-1)[idx].astype(np.float32)
    x = (u.astype(np.float32) - np.float32(intr.cx)) * z / np.float32(intr.fx)
    y = (v.astype(np.float32) - np.float32(intr.cy)) * z / np.float32(intr.fy)
    return np.stack([x, y, z], axis=1), idx


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) transform to (N, 3) points; returns (N, 3) of the input dtype."""
    R = T[:3, :3].astype(points.dtype)
    t = T[:3, 3].astype(points.dtype)
    return points @ R.T + t


def project(points_cam: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project camera-frame points to pixels.

    Args:
        points_cam: (N, 3) points in the optical frame (m).
        intr: intrinsics.

    Returns:
        u, v: (N,) int64 nearest pixel coordinates; in_view: (N,) bool, z > 0 and inside the image.
    """
    z = points_cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.rint(points_cam[:, 0] * intr.fx / z + intr.cx)
        v = np.rint(points_cam[:, 1] * intr.fy / z + intr.cy)
    ok = (z > 1e-6) & np.isfinite(u) & np.isfinite(v)
    ok &= (u >= 0) & (u < intr.width) & (v >= 0) & (v < intr.height)
    u = np.where(ok, u, 0).astype(np.int64)
    v = np.where(ok, v, 0).astype(np.int64)
    return u, v, ok
