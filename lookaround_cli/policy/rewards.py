"""Rewards of a macro-step: the increase of a map "potential" over the steps the goal took.

Summing the increases over an episode telescopes to the final potential, so the return of an
episode is what the robot collected (e.g. the paper's ``sum_ij H_T[i, j]`` at the end). Each
potential is a function of the robot's own maps only (:class:`~.state.ExplorationMap`).
"""

from __future__ import annotations

from collections.abc import Callable

from lookaround_cli.policy.config import RewardConfig
from lookaround_cli.policy.state import ExplorationMap


def potential_fn(config: RewardConfig) -> Callable[[ExplorationMap], float]:
    """The potential a reward config names.

    Returns:
        ``f(map) -> float``: ``disagreement`` in nats x m^2 (paper's sum of the top-down map times
        the cell area), ``coverage`` in m^2, ``seal`` and ``curiosity`` in voxels.
    """
    kind = config.kind
    if kind == "disagreement":
        return lambda m: m.disagreement_m2()
    if kind == "coverage":
        return lambda m: m.explored_m2()
    if kind == "seal":
        t = config.seal_threshold
        return lambda m: float(m.seal_voxels(t))
    if kind == "curiosity":
        p = config.curiosity_min_prob
        return lambda m: float(m.inconsistent_voxels(p))
    raise ValueError(f"unknown reward kind {kind!r}")


class RewardTracker:
    """Turns potentials into per-macro-step rewards.

    Args:
        config: which potential and its scale.
    """

    def __init__(self, config: RewardConfig) -> None:
        self.config = config
        self.scale = config.resolved_scale
        self._fn = potential_fn(config)
        self.last = 0.0

    def reset(self, m: ExplorationMap) -> None:
        """Start an episode at the map's current potential."""
        self.last = self._fn(m)

    def potential(self, m: ExplorationMap) -> float:
        return self._fn(m)

    def reward(self, m: ExplorationMap) -> float:
        """``scale * (potential now - potential at the previous call)``."""
        now = self._fn(m)
        r = self.scale * (now - self.last)
        self.last = now
        return float(r)
