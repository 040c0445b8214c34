"""Rewards of a macro-step: the increase of a map "potential" over the steps the goal took.

Summing the increases over an episode telescopes to the final potential, so the return of an
episode is what the robot collected (e.g. the paper's ``sum_ij H_T[i, j]`` at the end). Each
potential is a function of the robot's own maps only (:class:`~.state.ExplorationMap`).

``view-change`` (:class:`ViewChangeReward`) is the exception: it pays the entropy an instance gains
when it is re-observed from a new bearing (see :class:`~.config.RewardConfig`), so it keeps a
little state between calls (the previous instances' centroids and entropies, the path length).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lookaround_cli.policy.config import RewardConfig
from lookaround_cli.policy.state import ExplorationMap
from lookaround_cli.policy.views import ViewConfig, seen_sectors


def potential_fn(config: RewardConfig) -> Callable[[ExplorationMap], float]:
    """The potential a reward config names.

    Returns:
        ``f(map) -> float``: ``disagreement`` in nats x m^2 (paper's sum of the top-down map times
        the cell area), ``coverage`` in m^2, ``seal`` and ``curiosity`` in voxels.
    """
    kind = config.kind
    if kind == "view-change":
        raise ValueError("reward 'view-change' is not a potential; use ViewChangeReward (RewardTracker does)")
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


class ViewChangeReward:
    """Unscaled ``view-change`` reward: entropy gained by instances re-observed from a new bearing.

    Args:
        config: the reward settings (``view_*`` keys).

    Attributes:
        collected: the sum of the rewards since :meth:`reset` (nats).
        last_detail: per rewarded instance of the last call: centroid, entropy before/after, new sectors.
    """

    def __init__(self, config: RewardConfig) -> None:
        self.config = config
        self.view = ViewConfig(hfov_deg=config.view_hfov_deg, max_range_m=config.view_max_range_m,
                               n_sectors=config.view_sectors)
        self._t = 0
        self._xy = np.zeros((0, 2))
        self._h = np.zeros(0)
        self.collected = 0.0
        self.last_detail: list[dict] = []

    def _snapshot(self, m: ExplorationMap) -> None:
        inst = m.instances()
        self._t = len(m.trajectory)
        self._xy = inst.centroid[:, :2].copy() if len(inst) else np.zeros((0, 2))
        self._h = m.instance_scores().copy() if len(inst) else np.zeros(0)

    def reset(self, m: ExplorationMap) -> None:
        """Start an episode on the map as it is (nothing collected yet)."""
        self._snapshot(m)
        self.collected = 0.0
        self.last_detail = []

    def __call__(self, m: ExplorationMap) -> float:
        """The reward (nats) of the frames added since the previous call (or :meth:`reset`)."""
        inst = m.instances()
        r = 0.0
        self.last_detail = []
        if len(inst) and len(self._h):
            xy = inst.centroid[:, :2]
            traj = np.asarray(m.trajectory, np.float64).reshape(-1, 3)
            before = seen_sectors(xy, traj[:self._t], self.view)
            after = seen_sectors(xy, traj, self.view)
            fresh = (after & ~before).any(axis=1) & before.any(axis=1)
            d = np.linalg.norm(xy[:, None, :] - self._xy[None, :, :], axis=2)  # (U, U_prev)
            j = np.argmin(d, axis=1)
            matched = d[np.arange(len(xy)), j] <= self.config.view_match_radius_m
            h = m.instance_scores()
            for u in np.flatnonzero(fresh & matched):
                dh = float(h[u] - self._h[j[u]])
                gain = dh if self.config.view_signed else max(dh, 0.0)
                r += gain
                self.last_detail.append({"centroid_xy": xy[u].tolist(), "entropy_before": float(self._h[j[u]]),
                                         "entropy_after": float(h[u]), "new_sectors": np.flatnonzero(after[u] & ~before[u]).tolist(),
                                         "reward": gain})
        self._snapshot(m)
        self.collected += r
        return float(r)


class RewardTracker:
    """Turns potentials (or the ``view-change`` reward) into per-macro-step rewards.

    Args:
        config: which reward and its scale.
    """

    def __init__(self, config: RewardConfig) -> None:
        self.config = config
        self.scale = config.resolved_scale
        self._view = ViewChangeReward(config) if config.kind == "view-change" else None
        self._fn = potential_fn(config) if self._view is None else (lambda m: self._view.collected)
        self.last = 0.0

    def reset(self, m: ExplorationMap) -> None:
        """Start an episode at the map's current potential."""
        if self._view is not None:
            self._view.reset(m)
        self.last = self._fn(m)

    def potential(self, m: ExplorationMap) -> float:
        """The potential now (``view-change``: the reward collected so far, unscaled)."""
        return self._fn(m)

    def reward(self, m: ExplorationMap) -> float:
        """``scale * (potential now - potential at the previous call)``."""
        if self._view is not None:
            self._view(m)
        now = self._fn(m)
        r = self.scale * (now - self.last)
        self.last = now
        return float(r)
