"""Goal sources: what picks the next long-term goal at each decision point.

* :class:`PickerGoals` wraps the classic baselines of :mod:`lookaround_cli.policy.baselines`
  (``random-goals``, ``frontier``), which look at the robot's occupancy grid;
* :class:`LearnedGoals` runs a trained goal policy on the observation of
  :mod:`lookaround_cli.policy.observation`.

All of them see only the robot's own maps (:class:`~.state.ExplorationMap`) and pose.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from lookaround_cli.policy.baselines import GOAL_PICKERS, BaselineConfig, GoalPicker, make_goal_picker
from lookaround_cli.policy.checkpoint import LoadedPolicy, load_policy
from lookaround_cli.policy.observation import ObservationBuilder
from lookaround_cli.policy.planner import PlannerConfig
from lookaround_cli.policy.state import ExplorationMap


class GoalSource(Protocol):
    """Chooses goals on the robot's maps."""

    name: str

    def choose(self, m: ExplorationMap, pose: tuple[float, float, float], rng: np.random.Generator) -> np.ndarray | None:
        """The next goal (2,) (m) for a robot at ``pose`` (x, y, yaw), or None."""
        ...

    def reset(self) -> None:
        """Forget everything from the previous episode (called at the start of each)."""
        ...


class PickerGoals:
    """A baseline :class:`GoalPicker` (random goals, frontier) as a goal source.

    Args:
        picker: the picker.
    """

    def __init__(self, picker: GoalPicker) -> None:
        self.picker = picker
        self.name = picker.name

    def reset(self) -> None:
        if hasattr(self.picker, "reset"):
            self.picker.reset()

    def choose(self, m: ExplorationMap, pose: tuple[float, float, float], rng: np.random.Generator) -> np.ndarray | None:
        g = self.picker.pick(m.grid, np.array(pose[:2], float), rng)
        return None if g is None else np.asarray(g, float)


class LearnedGoals:
    """A trained goal policy as a goal source.

    Args:
        policy: the loaded policy.
        grid_cell_m: the occupancy grid's cell (m).
        deterministic: use the mean goal (else sample from the policy's distribution).

    Attributes:
        last_obs: the last observation built (for pictures).
        last_action: the last action (2,) in [-1, 1]^2.
    """

    def __init__(self, policy: LoadedPolicy, grid_cell_m: float, deterministic: bool = True) -> None:
        self.policy = policy
        self.builder = ObservationBuilder(policy.observation, grid_cell_m)
        self.deterministic = deterministic
        self.name = Path(policy.source).parent.name if Path(policy.source).name == "policy.pt" else Path(policy.source).stem
        self.last_obs: np.ndarray | None = None
        self.last_action: np.ndarray | None = None

    def reset(self) -> None:
        self.last_obs, self.last_action = None, None

    def choose(self, m: ExplorationMap, pose: tuple[float, float, float], rng: np.random.Generator) -> np.ndarray | None:
        obs = self.builder.build(m, pose)
        if self.deterministic:
            a = self.policy.act(obs, True)
        else:
            import torch

            # sampled goals follow the episode's generator (reproducible), without touching torch's global state
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(int(rng.integers(2**31)))
                a = self.policy.act(obs, False)
        self.last_obs, self.last_action = obs, a
        return self.builder.goal_from_action(a, pose)


def make_goal_source(spec: str, agent_radius_m: float = 0.18, turn_deg: float = 30.0, grid_cell_m: float = 0.05,
                     deterministic: bool = True) -> GoalSource:
    """A goal source from a CLI value: ``random-goals``, ``frontier``, or a policy file/folder.

    Raises:
        InputError: for an unknown name or an unreadable policy.
    """
    if spec in GOAL_PICKERS:
        return PickerGoals(make_goal_picker(spec, BaselineConfig(planner=PlannerConfig(agent_radius_m=agent_radius_m,
                                                                                      turn_deg=turn_deg))))
    return LearnedGoals(load_policy(spec), grid_cell_m, deterministic)
