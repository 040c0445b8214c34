"""Path planner on the robot's own occupancy grid: goal point -> discrete actions.

Fast marching (scikit-fmm) computes the geodesic distance to the goal over the cells a robot
centre may occupy (obstacles inflated by the robot radius plus a margin; unexplored cells count
as free by default, as in Active Neural SLAM). The robot then follows the steepest descent of that
field: it turns towards a waypoint ``lookahead_m`` along the path, or steps forward when facing
it. The field is recomputed whenever the map or the goal changes (the grid's ``version``).
Unreachable goals are reported, not silently skipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
import skfmm
from scipy import ndimage

from lookaround_cli.core.robot import Action, wrap_angle
from lookaround_cli.mapping.occupancy import OccupancyGrid, near_cells


@dataclass
class PlannerConfig:
    """Planner parameters.

    Attributes:
        agent_radius_m: robot radius (m).
        inflation_margin_m: extra clearance kept from obstacles (m).
        unknown_is_free: plan through unexplored cells.
        goal_radius_m: the goal counts as reached within this distance (m).
        lookahead_m: distance along the path of the waypoint the robot steers to (m).
        turn_deg: the robot's turn step (degrees); it steps forward when the waypoint lies within
            half a turn step of its heading.
        snap_radius_m: goals inside obstacles move to the nearest free cell within this (m).
        crop_margin_m: margin of the planning window around the explored map, robot and goal (m).
    """

    agent_radius_m: float = 0.18
    inflation_margin_m: float = 0.08
    unknown_is_free: bool = True
    goal_radius_m: float = 0.3
    lookahead_m: float = 0.5
    turn_deg: float = 30.0
    snap_radius_m: float = 0.75
    crop_margin_m: float = 1.5


class PlanStatus(str, Enum):
    """Outcome of a planning call."""

    MOVING = "moving"
    REACHED = "reached"
    UNREACHABLE = "unreachable"


@dataclass
class PlanResult:
    """One planning decision.

    Attributes:
        action: the action to take (STOP when reached or unreachable).
        status: moving, reached or unreachable.
        distance_m: geodesic distance to the goal (inf when unreachable).
        waypoint: (2,) point the robot steers to (m), or None.
        goal: (2,) goal actually planned to (after snapping), or None.
    """

    action: Action
    status: PlanStatus
    distance_m: float
    waypoint: np.ndarray | None
    goal: np.ndarray | None


@dataclass
class _Field:
    key: tuple
    dist: np.ndarray  # float64 (h, w), inf where unreachable
    off: tuple[int, int]  # (iy0, ix0) of the window in the grid
    goal: np.ndarray


def traversable(grid: OccupancyGrid, radius_m: float, unknown_is_free: bool = True) -> np.ndarray:
    """(H, W) bool cells a robot centre of ``radius_m`` may occupy on ``grid``."""
    ok = ~near_cells(grid.obstacle, radius_m, grid.cell_m)
    if not unknown_is_free:
        ok &= grid.explored
    return ok


def geodesic_distance(passable: np.ndarray, sources: np.ndarray, cell_m: float) -> np.ndarray:
    """Fast-marching distance (m) from the ``sources`` cells over ``passable`` cells.

    Args:
        passable: (H, W) bool.
        sources: (H, W) bool, at least one True cell inside ``passable``.
        cell_m: cell size (m).

    Returns:
        (H, W) float64 distance, inf where unreachable.
    """
    if not (sources & passable).any():
        return np.full(passable.shape, np.inf)
    phi = np.where(sources, -1.0, 1.0)
    try:
        d = skfmm.distance(np.ma.MaskedArray(phi, ~passable), dx=cell_m)
    except ValueError:  # no zero contour reachable
        return np.full(passable.shape, np.inf)
    out = np.ma.filled(d.astype(np.float64), np.inf)
    out[sources & passable] = 0.0
    out[~passable] = np.inf
    return np.maximum(out, 0.0)


class Planner:
    """Turns goal points into actions on an :class:`OccupancyGrid`.

    Args:
        config: parameters.
    """

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        self.goal: np.ndarray | None = None
        self._field: _Field | None = None
        self.replans = 0

    def set_goal(self, goal_xy: np.ndarray | tuple[float, float] | None) -> None:
        """Set (or clear) the goal (world x, y in m)."""
        self.goal = None if goal_xy is None else np.asarray(goal_xy, np.float64).reshape(2)
        self._field = None

    def _window(self, grid: OccupancyGrid, pts: list[np.ndarray]) -> tuple[int, int, int, int]:
        h, w = grid.shape
        ys, xs = np.nonzero(grid.explored)
        m = int(math.ceil(self.config.crop_margin_m / grid.cell_m))
        iy, ix = grid.world_to_cell(np.stack(pts))
        y0 = min(int(iy.min()), int(ys.min()) if len(ys) else h) - m
        y1 = max(int(iy.max()), int(ys.max()) if len(ys) else 0) + m + 1
        x0 = min(int(ix.min()), int(xs.min()) if len(xs) else w) - m
        x1 = max(int(ix.max()), int(xs.max()) if len(xs) else 0) + m + 1
        return max(y0, 0), min(y1, h), max(x0, 0), min(x1, w)

    def passable(self, grid: OccupancyGrid, robot_xy: np.ndarray,
                 window: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Planning mask: cells a robot centre may occupy (inflated obstacles removed).

        The robot's own disc is cleared of inflation (not of real obstacles), so that it can leave
        a spot the inflation margin swallowed after a noisy step close to a wall.

        Args:
            grid: the map.
            robot_xy: (2,) robot position (m).
            window: ``(y0, y1, x0, x1)`` cell window to compute (default: the whole grid).

        Returns:
            (y1 - y0, x1 - x0) bool.
        """
        cfg = self.config
        h, w = grid.shape
        y0, y1, x0, x1 = window if window is not None else (0, h, 0, w)
        r = cfg.agent_radius_m + cfg.inflation_margin_m
        k = int(math.ceil(r / grid.cell_m)) + 1
        py0, py1, px0, px1 = max(y0 - k, 0), min(y1 + k, h), max(x0 - k, 0), min(x1 + k, w)
        far = ~near_cells(grid.obstacle[py0:py1, px0:px1], r, grid.cell_m)
        if not cfg.unknown_is_free:
            far &= grid.explored[py0:py1, px0:px1]
        iy, ix = grid.disc_cells(np.asarray(robot_xy, float), r)
        raw_ok = ~grid.obstacle[iy, ix]
        inside = (iy >= py0) & (iy < py1) & (ix >= px0) & (ix < px1) & raw_ok
        far[iy[inside] - py0, ix[inside] - px0] = True
        return far[y0 - py0:y1 - py0, x0 - px0:x1 - px0]

    def window(self, grid: OccupancyGrid, pts: list[np.ndarray]) -> tuple[int, int, int, int]:
        """Cell window ``(y0, y1, x0, x1)`` around the explored map and the given points."""
        return self._window(grid, pts)

    def distance_field(self, grid: OccupancyGrid, robot_xy: np.ndarray) -> _Field | None:
        """Geodesic distance to the (snapped) goal, cached on the grid version."""
        if self.goal is None:
            return None
        key: tuple[Any, ...] = (grid.version, grid.shape, tuple(grid.origin), tuple(self.goal))
        if self._field is not None and self._field.key[:-1] == key:
            return self._field
        grid.ensure_contains(np.minimum(self.goal, robot_xy) - 0.5, np.maximum(self.goal, robot_xy) + 0.5)
        key = (grid.version, grid.shape, tuple(grid.origin), tuple(self.goal), tuple(np.asarray(robot_xy, float)))
        y0, y1, x0, x1 = self._window(grid, [self.goal, robot_xy])
        ok = self.passable(grid, robot_xy, (y0, y1, x0, x1))
        giy, gix = grid.world_to_cell(self.goal[None, :])
        gy, gx = int(giy[0]) - y0, int(gix[0]) - x0
        goal = self.goal.copy()
        if not ok[gy, gx]:
            # Snap to the nearest passable cell within snap_radius_m.
            d, (iy, ix) = ndimage.distance_transform_edt(~ok, return_indices=True)
            if d[gy, gx] * grid.cell_m <= self.config.snap_radius_m:
                gy, gx = int(iy[gy, gx]), int(ix[gy, gx])
                goal = grid.cell_to_world(np.array([gy + y0]), np.array([gx + x0]))[0]
        src = np.zeros_like(ok)
        src[gy, gx] = True
        dist = geodesic_distance(ok, src, grid.cell_m)
        self.replans += 1
        self._field = _Field(key, dist, (y0, x0), goal)
        return self._field

    def plan(self, grid: OccupancyGrid, x: float, y: float, yaw: float) -> PlanResult:
        """Decide the next action towards the goal.

        Args:
            grid: the robot's occupancy grid.
            x, y, yaw: the robot's planar pose (m, rad).

        Returns:
            The decision; ``status`` is UNREACHABLE when no path exists on the current map.
        """
        cfg = self.config
        if self.goal is None:
            return PlanResult(Action.STOP, PlanStatus.REACHED, 0.0, None, None)
        robot = np.array([x, y], float)
        if np.linalg.norm(self.goal - robot) <= cfg.goal_radius_m:
            return PlanResult(Action.STOP, PlanStatus.REACHED, float(np.linalg.norm(self.goal - robot)), None, self.goal)
        f = self.distance_field(grid, robot)
        assert f is not None
        if np.linalg.norm(f.goal - robot) <= cfg.goal_radius_m:
            return PlanResult(Action.STOP, PlanStatus.REACHED, float(np.linalg.norm(f.goal - robot)), None, f.goal)
        start = self._start_cell(grid, f, robot)
        if start is None and f.key[-1] != tuple(robot):
            # The cached field was built around another robot position; rebuild it around this one.
            self._field = None
            f = self.distance_field(grid, robot)
            assert f is not None
            start = self._start_cell(grid, f, robot)
        if start is None:
            return PlanResult(Action.STOP, PlanStatus.UNREACHABLE, math.inf, None, f.goal)
        cy, cx = start
        path = self._descend(f.dist, cy, cx, int(math.ceil(cfg.lookahead_m / grid.cell_m)))
        wy, wx = path[-1]
        wp = grid.cell_to_world(np.array([wy + f.off[0]]), np.array([wx + f.off[1]]))[0]
        if f.dist[wy, wx] == 0.0:
            wp = f.goal
        heading = math.atan2(wp[1] - y, wp[0] - x)
        diff = wrap_angle(heading - yaw)
        half = math.radians(cfg.turn_deg) / 2 + 1e-6
        if abs(diff) <= half or np.linalg.norm(wp - robot) < 1e-6:
            act = Action.FORWARD
        else:
            act = Action.TURN_LEFT if diff > 0 else Action.TURN_RIGHT
        return PlanResult(act, PlanStatus.MOVING, float(f.dist[cy, cx]), wp, f.goal)

    def _start_cell(self, grid: OccupancyGrid, f: _Field, robot: np.ndarray) -> tuple[int, int] | None:
        """Window cell to start descending from: the robot's own, or, when inflation swallowed it,
        the best reachable cell within the robot's radius plus margin."""
        iy, ix = grid.world_to_cell(robot[None, :])
        cy, cx = int(iy[0]) - f.off[0], int(ix[0]) - f.off[1]
        h, w = f.dist.shape
        if 0 <= cy < h and 0 <= cx < w and np.isfinite(f.dist[cy, cx]):
            return cy, cx
        k = int(math.ceil((self.config.agent_radius_m + self.config.inflation_margin_m) / grid.cell_m))
        y0, y1, x0, x1 = max(cy - k, 0), min(cy + k + 1, h), max(cx - k, 0), min(cx + k + 1, w)
        if y1 <= y0 or x1 <= x0:
            return None
        sub = f.dist[y0:y1, x0:x1]
        yy, xx = np.mgrid[y0:y1, x0:x1]
        near = np.hypot(yy - cy, xx - cx) * grid.cell_m
        cost = np.where(np.isfinite(sub) & (near <= k * grid.cell_m), sub + near, np.inf)
        if not np.isfinite(cost).any():
            return None
        j = int(np.argmin(cost))
        return int(yy.ravel()[j]), int(xx.ravel()[j])

    @staticmethod
    def _descend(dist: np.ndarray, y: int, x: int, steps: int) -> list[tuple[int, int]]:
        """Steepest-descent cells from (y, x), at most ``steps`` long (stops at the goal)."""
        h, w = dist.shape
        path = [(y, x)]
        nb = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]
        cost = [math.sqrt(2), 1, math.sqrt(2), 1, 1, math.sqrt(2), 1, math.sqrt(2)]
        walked = 0.0
        while walked < steps and dist[y, x] > 0:
            best, by, bx, bc = dist[y, x], y, x, 0.0
            for (dy, dx), c in zip(nb, cost):
                ny, nx = y + dy, x + dx
                if 0 <= ny < h and 0 <= nx < w and dist[ny, nx] < best:
                    best, by, bx, bc = dist[ny, nx], ny, nx, c
            if (by, bx) == (y, x):
                break
            y, x = by, bx
            walked += bc
            path.append((y, x))
        return path

    def path(self, grid: OccupancyGrid, x: float, y: float, max_m: float = 50.0) -> np.ndarray:
        """(N, 2) world points of the current path from (x, y) to the goal (empty if unreachable)."""
        robot = np.array([x, y], float)
        f = self.distance_field(grid, robot)
        if f is None:
            return np.zeros((0, 2))
        start = self._start_cell(grid, f, robot)
        if start is None:
            return np.zeros((0, 2))
        cy, cx = start
        cells = np.array(self._descend(f.dist, cy, cx, int(max_m / grid.cell_m)))
        return grid.cell_to_world(cells[:, 0] + f.off[0], cells[:, 1] + f.off[1])
