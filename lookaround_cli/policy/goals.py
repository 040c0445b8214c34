"""Goal sources: what picks the next long-term goal at each decision point.

* :class:`PickerGoals` wraps the classic baselines of :mod:`lookaround_cli.policy.baselines`
  (``random-goals``, ``frontier``), which look at the robot's occupancy grid;
* :class:`LearnedGoals` runs a trained goal policy on the observation of
  :mod:`lookaround_cli.policy.observation`;
* ``greedy-disagreement`` (:class:`~.greedy.GreedyDisagreementGoals`): a non-learned control that
  views the highest-disagreement instance from a new bearing, frontier otherwise;
* ``untrained`` / ``untrained:SEED``: the Look Around network with random weights (seeded, the
  settings new training runs start from) and the same goal sampling, the control that shows how
  much of a trained policy's result the sampling alone gives.

All of them see only the robot's own maps (:class:`~.state.ExplorationMap`) and pose.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.policy.baselines import GOAL_PICKERS, BaselineConfig, GoalPicker, make_goal_picker
from lookaround_cli.policy.observation import ObservationBuilder
from lookaround_cli.policy.planner import PlannerConfig
from lookaround_cli.policy.state import ExplorationMap

if TYPE_CHECKING:  # torch loads only when a learned policy is used (``sim record`` needs none)
    from lookaround_cli.policy.checkpoint import LoadedPolicy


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


#: Goal-source names besides the baseline pickers and policy files.
GREEDY = "greedy-disagreement"
UNTRAINED = "untrained"
CONTROL_NAMES: tuple[str, ...] = (GREEDY, UNTRAINED)
#: Every built-in (non-file) policy name, as ``--policy`` takes it.
BUILTIN_NAMES: tuple[str, ...] = (*GOAL_PICKERS, *CONTROL_NAMES)


def untrained_policy(seed: int = 0) -> LoadedPolicy:
    """The Look Around network with random weights drawn from ``seed`` (torch's global RNG untouched).

    It has the architecture, observation window and goal distribution (``log_std_init``) a new
    training run starts from (:func:`~.training.policy_kwargs_for` of the default config).
    """
    import torch

    from lookaround_cli.policy.checkpoint import LoadedPolicy, build_policy
    from lookaround_cli.policy.config import ObservationConfig, PPOTrainConfig
    from lookaround_cli.policy.training import policy_kwargs_for

    obs = ObservationConfig()
    kw = policy_kwargs_for(PPOTrainConfig())
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        pol = build_policy(obs, kw)
    return LoadedPolicy(pol, obs, {"policy_kwargs": kw, "train": {"steps": 0, "seed": int(seed)}}, f"{UNTRAINED}:{int(seed)}")


def _untrained_seed(spec: str) -> int | None:
    """The seed of an ``untrained`` / ``untrained:SEED`` spec, None for other specs."""
    if spec == UNTRAINED:
        return 0
    if spec.startswith(UNTRAINED + ":"):
        try:
            return int(spec.split(":", 1)[1])
        except ValueError:
            raise InputError(f"policy {spec!r}: expected untrained:SEED with an integer seed") from None
    return None


def make_goal_source(spec: str, agent_radius_m: float = 0.18, turn_deg: float = 30.0, grid_cell_m: float = 0.05,
                     deterministic: bool = True) -> GoalSource:
    """A goal source from a CLI value: ``random-goals``, ``frontier``, ``greedy-disagreement``,
    ``untrained[:SEED]``, or a policy file/folder.

    Raises:
        InputError: for an unknown name or an unreadable policy.
    """
    base = BaselineConfig(planner=PlannerConfig(agent_radius_m=agent_radius_m, turn_deg=turn_deg))
    if spec in GOAL_PICKERS:
        return PickerGoals(make_goal_picker(spec, base))
    if spec == GREEDY:
        from lookaround_cli.policy.greedy import GreedyDisagreementGoals

        return GreedyDisagreementGoals(baseline=base)
    seed = _untrained_seed(spec)
    if seed is not None:
        src = LearnedGoals(untrained_policy(seed), grid_cell_m, deterministic)
        src.name = spec
        return src
    from lookaround_cli.policy.checkpoint import load_policy

    return LearnedGoals(load_policy(spec), grid_cell_m, deterministic)
