"""Baseline goal pickers of the paper: random goals and frontier exploration.

A goal picker looks at the robot's own occupancy grid (never at ground truth) and returns a goal
point in the world x-y plane, which the :class:`~lookaround_cli.policy.planner.Planner` turns
into actions. Both baselines only pick goals the planner can reach on the current map.

* ``random-goals``: uniform over the explored free space (paper, "Random Goals").
* ``frontier``: the nearest (geodesic) cell on the frontier of the explored map (Yamauchi 1997,
  the paper's "Frontier Exploration"); falls back to a random goal when no frontier is left.
"""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Callable
from typing import Protocol

import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.mapping.occupancy import OccupancyGrid
from lookaround_cli.policy.planner import Planner, PlannerConfig, geodesic_distance


class GoalPicker(Protocol):
    """Chooses long-term goals from the robot's map."""

    name: str

    def pick(self, grid: OccupancyGrid, robot_xy: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        """A goal (2,) in world metres, or None when there is nowhere to go."""


@dataclass
class BaselineConfig:
    """Goal-picker parameters.

    Attributes:
        min_goal_distance_m: goals closer than this (geodesic) to the robot are not picked.
        min_frontier_cells: frontier segments (8-connected) with fewer cells are ignored.
        revisit_radius_m: frontier cells this close to an earlier frontier goal are ignored (the
            unknown behind them was not resolved by going there).
        planner: the planner settings used for reachability (robot radius, margin).
    """

    min_goal_distance_m: float = 1.0
    min_frontier_cells: int = 8
    revisit_radius_m: float = 0.75
    planner: PlannerConfig = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.planner is None:
            self.planner = PlannerConfig()


def reachable_distance(grid: OccupancyGrid, robot_xy: np.ndarray, planner_cfg: PlannerConfig) -> tuple[np.ndarray, np.ndarray]:
    """Geodesic distance (m) from the robot to every cell, and the planning mask used.

    Only a window around the explored map is computed; cells outside it are unreachable.

    Returns:
        dist: (H, W) float64, inf where unreachable; passable: (H, W) bool.
    """
    planner = Planner(planner_cfg)
    robot = np.asarray(robot_xy, float)
    y0, y1, x0, x1 = planner.window(grid, [robot])
    ok = np.zeros(grid.shape, bool)
    ok[y0:y1, x0:x1] = planner.passable(grid, robot, (y0, y1, x0, x1))
    src = np.zeros_like(ok)
    iy, ix = grid.world_to_cell(robot[None, :])
    if grid.in_bounds(iy, ix)[0]:
        src[iy[0], ix[0]] = True
        ok[iy[0], ix[0]] = True
    dist = np.full(grid.shape, np.inf)
    dist[y0:y1, x0:x1] = geodesic_distance(ok[y0:y1, x0:x1], src[y0:y1, x0:x1], grid.cell_m)
    return dist, ok


class RandomGoals:
    """Uniformly random goals in the explored free space that the robot can reach."""

    name = "random-goals"

    def __init__(self, config: BaselineConfig | None = None) -> None:
        self.config = config or BaselineConfig()

    def pick(self, grid: OccupancyGrid, robot_xy: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        dist, ok = reachable_distance(grid, robot_xy, self.config.planner)
        cand = grid.free & ok & np.isfinite(dist)
        far = cand & (dist >= self.config.min_goal_distance_m)
        pool = np.flatnonzero(far if far.any() else cand)
        if not len(pool):
            return None
        k = pool[int(rng.integers(len(pool)))]
        iy, ix = np.divmod(k, grid.shape[1])
        return grid.cell_to_world(np.array([iy]), np.array([ix]))[0]


class FrontierGoals:
    """The nearest reachable frontier cell (geodesic distance); random goals when none is left.

    Frontier segments smaller than ``min_frontier_cells`` and cells near earlier frontier goals
    are skipped, so the robot does not keep returning to unknown pockets it cannot resolve.
    """

    name = "frontier"

    def __init__(self, config: BaselineConfig | None = None) -> None:
        self.config = config or BaselineConfig()
        self._fallback = RandomGoals(self.config)
        self.visited: list[np.ndarray] = []

    def reset(self) -> None:
        """Forget earlier goals (a new episode)."""
        self.visited = []

    def pick(self, grid: OccupancyGrid, robot_xy: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        from scipy import ndimage

        dist, ok = reachable_distance(grid, robot_xy, self.config.planner)
        front = grid.frontier() & ok & np.isfinite(dist)
        if front.any() and self.config.min_frontier_cells > 1:
            lab, n = ndimage.label(front, structure=np.ones((3, 3)))
            sizes = np.bincount(lab.ravel())
            front &= (sizes >= self.config.min_frontier_cells)[lab] & (lab > 0)
        if front.any() and self.visited:
            ys, xs = np.nonzero(front)
            xy = grid.cell_to_world(ys, xs)
            near = np.zeros(len(xy), bool)
            for g in self.visited:
                near |= np.linalg.norm(xy - g[None, :], axis=1) < self.config.revisit_radius_m
            front[ys[near], xs[near]] = False
        far = front & (dist >= self.config.min_goal_distance_m)
        pool = far if far.any() else front
        if not pool.any():
            return self._fallback.pick(grid, robot_xy, rng)
        d = np.where(pool, dist, np.inf)
        k = int(np.argmin(d))
        iy, ix = np.divmod(k, grid.shape[1])
        goal = grid.cell_to_world(np.array([iy]), np.array([ix]))[0]
        self.visited.append(goal)
        return goal


#: Registered goal pickers by CLI name.
GOAL_PICKERS: dict[str, Callable[..., GoalPicker]] = {"random-goals": RandomGoals, "frontier": FrontierGoals}


def make_goal_picker(name: str, config: BaselineConfig | None = None) -> GoalPicker:
    """A goal picker by name.

    Raises:
        InputError: for an unknown name.
    """
    if name not in GOAL_PICKERS:
        raise InputError(f"unknown policy {name!r}; choose one of: {', '.join(GOAL_PICKERS)}")
    return GOAL_PICKERS[name](config)
