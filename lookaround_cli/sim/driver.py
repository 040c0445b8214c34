"""Goal-driven navigation on the robot's own map: goal picker + occupancy grid + planner.

Every ``goal_interval`` steps (the paper: 20), or when the goal is reached or turns out to be
unreachable, the goal picker chooses a new long-term goal on the occupancy grid built from the
robot's own depth; the planner turns it into forward/turn actions. Collisions the depth did not
explain are written into the grid so the planner routes around them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.mapping.occupancy import OccupancyConfig, OccupancyGrid
from lookaround_cli.policy.baselines import GoalPicker
from lookaround_cli.policy.planner import PlanResult, PlanStatus, Planner, PlannerConfig
from lookaround_cli.sim.agent import Action, AgentState, MoveResult


@dataclass
class DriverConfig:
    """Driver parameters.

    Attributes:
        goal_interval: steps between long-term goals.
        occupancy: the robot's map.
        planner: the planner.
        max_repicks: new goals tried in one step when the current one is reached/unreachable.
    """

    goal_interval: int = 20
    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    max_repicks: int = 3


@dataclass
class DriverEvent:
    """Something the driver did at a step (for logs and pictures)."""

    step: int
    kind: str  # "goal", "reached", "unreachable", "collision", "no-goal"
    xy: tuple[float, float] | None = None


class GoalDriver:
    """Drives an agent from goals chosen by a :class:`GoalPicker`.

    Args:
        picker: the goal picker (``random-goals``, ``frontier``, or a learned policy).
        intr: the depth camera's intrinsics.
        config: parameters.
        rng: random generator of the goal picker.
        floor_z: floor height (m).
    """

    def __init__(self, picker: GoalPicker, intr: Intrinsics, config: DriverConfig | None = None,
                 rng: np.random.Generator | None = None, floor_z: float = 0.0) -> None:
        self.picker = picker
        self.intr = intr
        self.config = config or DriverConfig()
        self.rng = rng or np.random.default_rng()
        self.floor_z = floor_z
        self.grid: OccupancyGrid | None = None
        self.planner = Planner(self.config.planner)
        self.events: list[DriverEvent] = []
        self.goals: list[np.ndarray] = []
        self._since_goal = 0
        self._step = 0
        self.last_plan: PlanResult | None = None

    def reset(self, state: AgentState) -> None:
        """Start a new episode with an empty map centred on the robot."""
        self.grid = OccupancyGrid(self.config.occupancy, center=(state.x, state.y), floor_z=self.floor_z)
        if hasattr(self.picker, "reset"):
            self.picker.reset()
        self.planner.set_goal(None)
        self.events, self.goals = [], []
        self._since_goal = 0
        self._step = 0
        self.last_plan = None

    def observe(self, depth_m: np.ndarray, T_world_cam: np.ndarray, state: AgentState) -> None:
        """Add the robot's depth to its map (and the floor under the robot)."""
        assert self.grid is not None, "call reset() first"
        self.grid.integrate(depth_m, self.intr, T_world_cam)
        self.grid.mark_visited(state.xy, self.config.planner.agent_radius_m)

    def _new_goal(self, state: AgentState) -> bool:
        assert self.grid is not None
        goal = self.picker.pick(self.grid, state.xy, self.rng)
        self._since_goal = 0
        if goal is None:
            self.planner.set_goal(None)
            self.events.append(DriverEvent(self._step, "no-goal"))
            return False
        self.planner.set_goal(goal)
        self.goals.append(np.asarray(goal, float))
        self.events.append(DriverEvent(self._step, "goal", (float(goal[0]), float(goal[1]))))
        return True

    def act(self, state: AgentState) -> Action:
        """The next action (never STOP: with nothing to do the robot turns and looks around)."""
        assert self.grid is not None, "call reset() first"
        if self.planner.goal is None or self._since_goal >= self.config.goal_interval:
            self._new_goal(state)
        res = self.planner.plan(self.grid, state.x, state.y, state.yaw)
        tries = 0
        while res.status != PlanStatus.MOVING and tries < self.config.max_repicks:
            if self.planner.goal is not None:
                self.events.append(DriverEvent(self._step, res.status.value, None if res.goal is None else (float(res.goal[0]), float(res.goal[1]))))
            if not self._new_goal(state):
                break
            res = self.planner.plan(self.grid, state.x, state.y, state.yaw)
            tries += 1
        self.last_plan = res
        self._since_goal += 1
        self._step += 1
        if res.status != PlanStatus.MOVING:
            return Action.TURN_LEFT
        return res.action

    def report(self, move: MoveResult, before: AgentState) -> None:
        """Tell the driver what the action did; collisions block the cells ahead."""
        assert self.grid is not None
        if move.collided:
            self.grid.mark_collision(move.state.xy, before.yaw, self.config.planner.agent_radius_m)
            self.events.append(DriverEvent(self._step, "collision", (move.state.x, move.state.y)))
