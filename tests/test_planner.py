"""Planner and goal pickers: reachable goals are reached, unreachable ones reported, replanning."""

from __future__ import annotations

import math

import numpy as np

from lookaround_cli.core.robot import Action, wrap_angle
from lookaround_cli.mapping.occupancy import OccupancyConfig, OccupancyGrid
from lookaround_cli.policy.baselines import FrontierGoals, RandomGoals, make_goal_picker
from lookaround_cli.policy.planner import PlanStatus, Planner, PlannerConfig
from lookaround_cli.sim.generator import generate_apartment
from lookaround_cli.sim.simulator import SimConfig


def _room_grid(gap: bool = True) -> OccupancyGrid:
    """A 6 x 4 m explored room split by a wall at x = 3 with a 0.9 m gap (or none)."""
    g = OccupancyGrid(OccupancyConfig(cell_m=0.05, initial_size_m=8.0), center=(3.0, 2.0))
    ys, xs = np.mgrid[0:g.shape[0], 0:g.shape[1]]
    xy = g.cell_to_world(ys.ravel(), xs.ravel()).reshape(g.shape + (2,))
    inside = (xy[..., 0] > 0) & (xy[..., 0] < 6) & (xy[..., 1] > 0) & (xy[..., 1] < 4)
    g.explored[:] = inside
    wall = (np.abs(xy[..., 0] - 3.0) < 0.05) & inside
    if gap:
        wall &= ~((xy[..., 1] > 1.5) & (xy[..., 1] < 2.4))
    border = ~inside & (xy[..., 0] > -0.2) & (xy[..., 0] < 6.2) & (xy[..., 1] > -0.2) & (xy[..., 1] < 4.2)
    g.obstacle_hits[wall | border] = 10
    g.version += 1
    return g


def _drive(planner: Planner, grid: OccupancyGrid, x: float, y: float, yaw: float, steps: int = 200):
    """Ideal kinematics on the grid; returns the final status, pose and the visited points."""
    path = [(x, y)]
    for _ in range(steps):
        res = planner.plan(grid, x, y, yaw)
        if res.status != PlanStatus.MOVING:
            return res.status, (x, y, yaw), np.array(path)
        if res.action == Action.FORWARD:
            x, y = x + 0.25 * math.cos(yaw), y + 0.25 * math.sin(yaw)
            path.append((x, y))
        elif res.action == Action.TURN_LEFT:
            yaw = wrap_angle(yaw + math.radians(30))
        elif res.action == Action.TURN_RIGHT:
            yaw = wrap_angle(yaw - math.radians(30))
    return PlanStatus.MOVING, (x, y, yaw), np.array(path)


def test_reaches_goal_through_the_gap_and_keeps_clear_of_walls():
    g = _room_grid(gap=True)
    p = Planner(PlannerConfig())
    p.set_goal((5.0, 3.5))
    status, (x, y, _), path = _drive(p, g, 1.0, 0.6, 0.0)
    assert status == PlanStatus.REACHED
    assert math.hypot(x - 5.0, y - 3.5) <= p.config.goal_radius_m
    crossing = path[np.argmax(path[:, 0] > 3.0)]
    assert 1.5 < crossing[1] < 2.4  # went through the gap
    # Path points stay away from the wall and the border.
    obs = g.cell_to_world(*np.nonzero(g.obstacle))
    d = np.min(np.linalg.norm(path[:, None, :] - obs[None, :, :], axis=2), axis=1)
    assert d.min() > 0.18


def test_reports_unreachable_goal_and_replans_when_the_map_changes():
    g = _room_grid(gap=False)
    p = Planner(PlannerConfig())
    p.set_goal((5.0, 3.0))
    res = p.plan(g, 1.0, 1.0, 0.0)
    assert res.status == PlanStatus.UNREACHABLE and res.action == Action.STOP and math.isinf(res.distance_m)
    # Opening the wall (a map update) makes the goal reachable: the planner replans by itself.
    n = p.replans
    g2 = _room_grid(gap=True)
    g.obstacle_hits[:] = g2.obstacle_hits
    g.version += 1
    res = p.plan(g, 1.0, 1.0, 0.0)
    assert p.replans == n + 1 and res.status == PlanStatus.MOVING and math.isfinite(res.distance_m)
    p.plan(g, 1.0, 1.0, 0.0)
    assert p.replans == n + 1  # unchanged map: cached field
    # A goal inside an obstacle is snapped to the nearest free cell.
    p.set_goal((3.0, 1.0))
    res = p.plan(g, 1.0, 1.0, 0.0)
    assert res.status == PlanStatus.MOVING and abs(res.goal[0] - 3.0) > 0.2
    # A goal outside the map's reach (beyond the closed border) is unreachable.
    p.set_goal((7.5, 2.0))
    assert p.plan(g, 1.0, 1.0, 0.0).status == PlanStatus.UNREACHABLE


def test_goal_pickers():
    g = _room_grid(gap=True)
    rng = np.random.default_rng(0)
    rg = RandomGoals()
    goals = np.array([rg.pick(g, np.array([1.0, 1.0]), rng) for _ in range(30)])
    assert np.all((goals[:, 0] > 0) & (goals[:, 0] < 6) & (goals[:, 1] > 0) & (goals[:, 1] < 4))
    assert goals[:, 0].std() > 0.5 and (goals[:, 0] > 3).any() and (goals[:, 0] < 3).any()
    # Unexplored space on the right half: the frontier goal is at the edge of the explored part.
    g.explored[:, g.world_to_cell(np.array([[4.0, 0.0]]))[1][0]:] = False
    fg = FrontierGoals()
    goal = fg.pick(g, np.array([1.0, 1.0]), rng)
    assert 3.5 < goal[0] < 4.1
    assert make_goal_picker("frontier").name == "frontier"


def test_frontier_driver_explores_a_scene():
    from lookaround_cli.policy.config import ExplorerConfig
    from lookaround_cli.policy.explorer import Explorer
    from lookaround_cli.policy.goals import PickerGoals
    from lookaround_cli.policy.interface import SimBackend
    from lookaround_cli.policy.record import drive_per_step

    scene = generate_apartment(1, "plain")
    backend = SimBackend(scene, SimConfig(width=128, height=96, noise=False, seed=1))
    ex = Explorer(backend, None, ExplorerConfig(episode_steps=80, replan_every=1), len(scene.classes))
    start = ex.reset().state.xy
    run = drive_per_step(ex, PickerGoals(make_goal_picker("frontier")), np.random.default_rng(0))
    assert ex.steps == 80 and ex.map is not None
    far = max(float(np.linalg.norm(np.array(p[:2]) - start)) for p in ex.map.trajectory)
    assert ex.map.grid.explored_area_m2() > 10.0
    assert far > 1.5 and len(run.goals) >= 2
    assert len(ex.map.voxels) == 0  # no detector: occupancy only


class _CountingGoals:
    """A goal source that answers ``goal_of(pose)`` and counts its calls."""

    name = "counting"

    def __init__(self, goal_of) -> None:
        self.goal_of, self.calls = goal_of, 0

    def reset(self) -> None:
        self.calls = 0

    def choose(self, m, pose, rng):
        self.calls += 1
        return self.goal_of(pose)


def _turning_run(goal_of, steps: int = 6):
    from lookaround_cli.policy.config import ExplorerConfig
    from lookaround_cli.policy.explorer import Explorer
    from lookaround_cli.policy.interface import SimBackend
    from lookaround_cli.policy.record import drive_per_step

    scene = generate_apartment(1, "plain")
    ex = Explorer(SimBackend(scene, SimConfig(width=48, height=36, noise=False, seed=1)), None,
                  ExplorerConfig(episode_steps=steps, goal_interval=4, replan_every=1), len(scene.classes))
    yaw0 = ex.reset().state.yaw
    src = _CountingGoals(goal_of)
    run = drive_per_step(ex, src, np.random.default_rng(0))
    assert ex.map is not None and ex.steps == steps
    # Nothing to drive to: the robot turned left in place at every step.
    xy = np.array([p[:2] for p in ex.map.trajectory])
    assert np.allclose(xy, xy[0])
    assert math.isclose(wrap_angle(ex.state.yaw - yaw0 - steps * math.radians(30.0)), 0.0, abs_tol=1e-9)
    return src.calls, run


def test_per_step_schedule_repicks_when_no_goal():
    # Each step: a goal is due (none held), the source has none, one more try, then a turn.
    calls, run = _turning_run(lambda pose: None)
    assert calls == 2 * 6 and run.goals == [] and run.collisions == 0


def test_per_step_schedule_repicks_up_to_three_times_when_reached():
    # The goal is always where the robot stands (reached at once): the first step picks one goal
    # and three more, every later step keeps the held goal (it is not due yet) and tries three more.
    calls, run = _turning_run(lambda pose: np.array(pose[:2], float))
    assert calls == 4 + 3 * 5 and len(run.goals) == calls
