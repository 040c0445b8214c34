"""From which bearings the robot has seen each map instance (for the greedy picker and the view reward).

A pose "sees" an instance when the instance's centroid lies inside the camera's horizontal field
of view and within the map's depth range; occlusion is not tested (the robot's maps do not say
what hid what). The bearing of a view is the direction from the instance to the robot
(rad, from world +x towards +y), binned into ``n_sectors`` equal sectors, sector 0 centred on +x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ViewConfig:
    """What counts as a view of an instance.

    Attributes:
        hfov_deg: the camera's horizontal field of view (degrees). 79 (the simulator styles'
            camera; our choice for recordings).
        min_range_m, max_range_m: centroid distances (m) that count as a view (the map's depth
            range, 0.5-10 m, by default; our choice 0.5-4 m: farther views are blurred guesses).
        n_sectors: bearing sectors around an instance (our choice: 8, 45 degrees each).
    """

    hfov_deg: float = 79.0
    min_range_m: float = 0.5
    max_range_m: float = 4.0
    n_sectors: int = 8

    def __post_init__(self) -> None:
        if not 1 <= self.hfov_deg < 360:
            raise ValueError(f"hfov_deg {self.hfov_deg} must be in [1, 360)")
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ValueError(f"need 0 <= min_range_m < max_range_m, got {self.min_range_m}, {self.max_range_m}")
        if self.n_sectors < 1:
            raise ValueError(f"n_sectors must be at least 1, got {self.n_sectors}")


def bearing_sector(bearing: np.ndarray, n_sectors: int) -> np.ndarray:
    """Sector index in ``0..n_sectors-1`` of bearings (rad); sector 0 is centred on +x."""
    w = 2 * np.pi / n_sectors
    return (np.floor((np.asarray(bearing) + w / 2) / w).astype(np.int64)) % n_sectors


def sector_centre(k: np.ndarray | int, n_sectors: int) -> np.ndarray:
    """Centre bearing (rad) of sector(s) ``k``."""
    return np.asarray(k, np.float64) * (2 * np.pi / n_sectors)


def seen_sectors(centroids_xy: np.ndarray, poses: np.ndarray, config: ViewConfig) -> np.ndarray:
    """Which bearing sectors each instance was seen from.

    Args:
        centroids_xy: (U, 2) instance centroids (m).
        poses: (T, 3) robot poses ``(x, y, yaw)`` (m, m, rad); the camera looks along ``yaw``.
        config: field of view, range, sectors.

    Returns:
        (U, n_sectors) bool.
    """
    c = np.asarray(centroids_xy, np.float64).reshape(-1, 2)
    p = np.asarray(poses, np.float64).reshape(-1, 3)
    out = np.zeros((len(c), config.n_sectors), bool)
    if not len(c) or not len(p):
        return out
    d = p[None, :, :2] - c[:, None, :]  # (U, T, 2): instance -> robot
    dist = np.hypot(d[..., 0], d[..., 1])
    to_obj = np.arctan2(-d[..., 1], -d[..., 0])  # direction robot -> instance
    off = np.abs((to_obj - p[None, :, 2] + np.pi) % (2 * np.pi) - np.pi)
    vis = (off <= np.radians(config.hfov_deg) / 2) & (dist >= config.min_range_m) & (dist <= config.max_range_m)
    sec = bearing_sector(np.arctan2(d[..., 1], d[..., 0]), config.n_sectors)
    u, t = np.nonzero(vis)
    out[u, sec[u, t]] = True
    return out
