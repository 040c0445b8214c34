"""Lens distortion removal at ingest, so that everything downstream is pinhole."""

from __future__ import annotations

import cv2
import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.geometry.camera import Intrinsics

_PLUMB = {"plumb_bob", "rational_polynomial", "brown_conrady", "radtan", "opencv", "kannala_brandt_radtan"}
_FISHEYE = {"equidistant", "fisheye", "kannala_brandt"}


class Undistorter:
    """Remaps colour (bilinear) and depth (nearest, so no mixed depths at edges) to the pinhole model.

    The output keeps the camera matrix ``K`` (same size, same intrinsics), so the dataset's
    intrinsics are the calibration's ``K``.

    Args:
        intr: pinhole part of the calibration.
        D: distortion coefficients as published (``plumb_bob``: k1 k2 t1 t2 k3; ``rational_polynomial``:
            8 values; ``equidistant``: k1..k4).
        model: ROS distortion model name; ``""`` is taken as plumb_bob.
        where: topic or file name for error messages.

    Raises:
        InputError: for a distortion model that cannot be removed.
    """

    def __init__(self, intr: Intrinsics, D: list[float] | np.ndarray, model: str, where: str) -> None:
        self.intr = intr
        d = np.asarray(D, dtype=np.float64).reshape(-1)
        self.needed = bool(d.size and np.any(np.abs(d) > 1e-9))
        self.maps: tuple[np.ndarray, np.ndarray] | None = None
        if not self.needed:
            return
        m = (model or "plumb_bob").lower()
        size = (intr.width, intr.height)
        if m in _PLUMB:
            self.maps = cv2.initUndistortRectifyMap(intr.K, d, None, intr.K, size, cv2.CV_32FC1)
        elif m in _FISHEYE:
            if d.size < 4:
                raise InputError(f"{where}: equidistant distortion needs 4 coefficients, got {d.size}")
            self.maps = cv2.fisheye.initUndistortRectifyMap(intr.K, d[:4], np.eye(3), intr.K, size, cv2.CV_32FC1)
        else:
            raise InputError(f"{where}: distortion model {model!r} cannot be removed; rectify the images first "
                             "(image_proc) or pass `undistort=False` if the coefficients can be ignored")

    def color(self, img: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 -> undistorted, same shape."""
        if self.maps is None:
            return img
        return cv2.remap(img, self.maps[0], self.maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def depth(self, depth_m: np.ndarray) -> np.ndarray:
        """(H, W) float32 metres -> undistorted (nearest neighbour; invalid stays 0)."""
        if self.maps is None:
            return depth_m
        return cv2.remap(depth_m, self.maps[0], self.maps[1], cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
