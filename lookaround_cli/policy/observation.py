"""The policy's observation: agent-centred, north-up top-down maps as a uint8 image.

Design (our choice, documented in the model card): the observation is a ``(C, S, S)`` uint8 image
(``S = ObservationConfig.size``, default 128) over a square window of the world x-y plane centred
on the robot, with world +x to the right and world +y up (row 0 is the northern edge). It is
*egocentric in translation* (the robot is always at the centre) and *allocentric in orientation*
(north-up; the heading is drawn instead of rotating the maps, so no map is resampled and cells
stay crisp). Every channel comes from the robot's own sensors and detections; none is ground
truth:

====  ==============  ======================================================================
 ch   name            content (0..255)
====  ==============  ======================================================================
 0    disagreement    top-down disagreement map (paper's H_t), max over the cell,
                      ``255 * H / disagreement_full_scale`` clipped
 1    explored        fraction of the cell the robot's depth has covered
 2    obstacle        any obstacle (depth points in the body's height band, or bumps)
 3    objects         any detected instance's footprint (confident or not)
 4    agent           the robot's path so far (128) and its heading tick and position (255)
====  ==============  ======================================================================

Images are ``uint8`` in ``[0, 255]`` and channel-first, so stable-baselines3 recognises them as
images and scales them to ``[0, 1]`` itself (``normalize_images``).

The action is a point of that window: ``a in [-1, 1]^2`` maps to the goal
``robot_xy + a * goal_range * S * cell / 2`` (``a[0]`` along world +x, ``a[1]`` along world +y).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from lookaround_cli.policy.config import ObservationConfig
from lookaround_cli.policy.state import ExplorationMap

CHANNELS: tuple[str, ...] = ("disagreement", "explored", "obstacle", "objects", "agent")


def _crop(src: np.ndarray, y0: int, x0: int, n: int) -> np.ndarray:
    """``src[y0:y0+n, x0:x0+n]`` with zero padding outside ``src``."""
    h, w = src.shape
    out = np.zeros((n, n), src.dtype)
    sy0, sy1 = max(y0, 0), min(y0 + n, h)
    sx0, sx1 = max(x0, 0), min(x0 + n, w)
    if sy1 > sy0 and sx1 > sx0:
        out[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = src[sy0:sy1, sx0:sx1]
    return out


class ObservationBuilder:
    """Builds observations and converts actions to goals.

    Args:
        config: window size and resolution.
        grid_cell_m: the occupancy grid's cell (m); ``config.cell_m`` must be a multiple of it.
    """

    def __init__(self, config: ObservationConfig, grid_cell_m: float) -> None:
        self.config = config
        self.grid_cell_m = float(grid_cell_m)
        f = config.cell_m / grid_cell_m
        if abs(f - round(f)) > 1e-6 or round(f) < 1:
            raise ValueError(f"observation cell {config.cell_m} m is not a multiple of the grid cell {grid_cell_m} m")
        self.factor = int(round(f))

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(C, S, S)``."""
        return (len(CHANNELS), self.config.size, self.config.size)

    def window_origin(self, m: ExplorationMap, xy: np.ndarray) -> tuple[int, int]:
        """Fine-grid cell ``(iy0, ix0)`` of the window's south-west corner, snapped to grid cells."""
        g = m.grid
        half = self.config.size * self.factor / 2.0
        ix0 = int(round((xy[0] - g.origin[0]) / g.cell_m - half))
        iy0 = int(round((xy[1] - g.origin[1]) / g.cell_m - half))
        return iy0, ix0

    def window_bounds(self, xy: np.ndarray) -> tuple[float, float, float, float]:
        """World ``(x0, x1, y0, y1)`` of the window centred on ``xy`` (m)."""
        h = self.config.half_extent_m
        return xy[0] - h, xy[0] + h, xy[1] - h, xy[1] + h

    def build(self, m: ExplorationMap, state: tuple[float, float, float]) -> np.ndarray:
        """The observation of the robot at ``state`` on its maps.

        Args:
            m: the robot's maps.
            state: ``(x, y, yaw)`` of the robot (m, m, rad).

        Returns:
            ``(C, S, S)`` uint8 (see the module docstring for the channels).
        """
        cfg = self.config
        S, f = cfg.size, self.factor
        n = S * f
        xy = np.array(state[:2], float)
        iy0, ix0 = self.window_origin(m, xy)
        g = m.grid

        def pool(a: np.ndarray, how: str) -> np.ndarray:
            c = _crop(a, iy0, ix0, n)
            if c.dtype == bool:
                c = c.view(np.uint8)
            if how == "max":  # two reductions over contiguous axes: much faster than axis=(1, 3)
                r = c.reshape(S, f, n).max(axis=1).reshape(S, S, f).max(axis=2)
            else:
                r = c.reshape(S, f, n).sum(axis=1, dtype=np.float32).reshape(S, S, f).sum(axis=2) / np.float32(f * f)
            return r[::-1]  # north up

        out = np.zeros(self.shape, np.uint8)
        dis = pool(m.disagreement_on_grid().values.astype(np.float32), "max")
        out[0] = np.clip(np.rint(dis * (255.0 / cfg.disagreement_full_scale)), 0, 255).astype(np.uint8)
        out[1] = np.rint(pool(g.explored, "mean") * 255.0).astype(np.uint8)
        out[2] = pool(g.obstacle, "max") * 255
        out[3] = pool(m.instance_footprint_on_grid(), "max") * 255
        out[4] = self._agent_channel(m, xy, float(state[2]), iy0, ix0)
        return out

    def _to_px(self, pts: np.ndarray, m: ExplorationMap, iy0: int, ix0: int) -> np.ndarray:
        """(N, 2) world points -> (N, 2) float pixel (col, row) in the north-up window."""
        g = m.grid
        S, f = self.config.size, self.factor
        col = ((pts[:, 0] - g.origin[0]) / g.cell_m - ix0) / f
        row_s = ((pts[:, 1] - g.origin[1]) / g.cell_m - iy0) / f  # rows from the south edge
        return np.stack([col - 0.5, S - row_s - 0.5], axis=1)

    def _agent_channel(self, m: ExplorationMap, xy: np.ndarray, yaw: float, iy0: int, ix0: int) -> np.ndarray:
        S = self.config.size
        img = np.zeros((S, S), np.uint8)
        if len(m.trajectory) > 1:
            px = np.rint(self._to_px(np.asarray(m.trajectory)[:, :2], m, iy0, ix0)).astype(np.int32)
            cv2.polylines(img, [px.reshape(-1, 1, 2)], False, 128, 1)
        c = self._to_px(xy[None, :], m, iy0, ix0)[0]
        tip = xy + self.config.heading_len_m * np.array([math.cos(yaw), math.sin(yaw)])
        t = self._to_px(tip[None, :], m, iy0, ix0)[0]
        cv2.line(img, (int(round(c[0])), int(round(c[1]))), (int(round(t[0])), int(round(t[1]))), 255, 1)
        cv2.circle(img, (int(round(c[0])), int(round(c[1]))), 1, 255, -1)
        return img

    # ------------------------------------------------------------------------ actions
    def goal_from_action(self, action: np.ndarray, state: tuple[float, float, float]) -> np.ndarray:
        """World goal (2,) (m) of an action ``a in [-1, 1]^2`` (clipped) for a robot at ``state``."""
        a = np.clip(np.asarray(action, np.float64).reshape(2), -1.0, 1.0)
        return np.array(state[:2], float) + a * self.config.goal_range * self.config.half_extent_m

    def action_from_goal(self, goal_xy: np.ndarray, state: tuple[float, float, float]) -> np.ndarray:
        """Inverse of :meth:`goal_from_action` (clipped to the window)."""
        d = (np.asarray(goal_xy, np.float64) - np.array(state[:2], float)) / (self.config.goal_range * self.config.half_extent_m)
        return np.clip(d, -1.0, 1.0).astype(np.float32)
