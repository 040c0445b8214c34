"""``greedy-disagreement``: a non-learned control for Look Around (issue 20).

At each decision point it takes the map instances in order of disagreement (entropy of their
consistent probabilities, highest first) and drives to a point from which the robot would view
the first of them from a bearing sector it has not seen it from yet (:mod:`.views`): a free,
reachable cell at a viewing distance along the centre of an unseen sector, the geodesically
nearest one. A sector is tried once per instance (a view that turns out to be blocked is not
retried). When no instance has an unseen, reachable sector left (or the map has none), it falls
back to frontier exploration. It sees only the robot's own maps, like every goal source.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lookaround_cli.policy.baselines import BaselineConfig, FrontierGoals, reachable_distance
from lookaround_cli.policy.state import ExplorationMap
from lookaround_cli.policy.views import ViewConfig, sector_centre, seen_sectors


@dataclass(frozen=True)
class GreedyConfig:
    """Settings of the greedy disagreement picker (all our choices).

    Attributes:
        view: what counts as a view of an instance (field of view, range, sectors).
        view_distances_m: distances (m) from the instance's centroid at which goals are tried,
            nearest first.
        min_disagreement: instances with a lower entropy (nats) are not targets.
        match_radius_m: a tried sector belongs to the instance whose centroid is this close to the
            one it was tried for (instance ids change as the map grows).
    """

    view: ViewConfig = field(default_factory=ViewConfig)
    view_distances_m: tuple[float, ...] = (1.25, 1.75, 2.25, 2.75)
    min_disagreement: float = 1e-3
    match_radius_m: float = 0.5


class GreedyDisagreementGoals:
    """Goal source: view the highest-disagreement instance from a new bearing; frontier otherwise.

    Args:
        config: picker settings.
        baseline: reachability and frontier-fallback settings.

    Attributes:
        last: what the last decision was (``{"mode": "instance"|"frontier", ...}``), for tests and
            pictures.
    """

    name = "greedy-disagreement"

    def __init__(self, config: GreedyConfig | None = None, baseline: BaselineConfig | None = None) -> None:
        self.config = config or GreedyConfig()
        self.baseline = baseline or BaselineConfig()
        self.frontier = FrontierGoals(self.baseline)
        self.tried: list[tuple[np.ndarray, int]] = []
        self.last: dict = {}

    def reset(self) -> None:
        self.tried = []
        self.frontier.reset()
        self.last = {}

    def _tried_mask(self, centroid_xy: np.ndarray) -> np.ndarray:
        n = self.config.view.n_sectors
        m = np.zeros(n, bool)
        for xy, k in self.tried:
            if np.linalg.norm(xy - centroid_xy) < self.config.match_radius_m:
                m[k] = True
        return m

    def choose(self, m: ExplorationMap, pose: tuple[float, float, float], rng: np.random.Generator) -> np.ndarray | None:
        """The next goal (2,) (m): a new view of the most disagreed-upon instance, else a frontier goal."""
        cfg = self.config
        robot = np.array(pose[:2], float)
        inst = m.instances()
        if len(inst):
            scores = m.instance_scores()
            order = [int(u) for u in np.argsort(-scores, kind="stable") if scores[u] > cfg.min_disagreement]
            if order:
                g = m.grid
                dist, ok = reachable_distance(g, robot, self.baseline.planner)
                reach = g.free & ok & np.isfinite(dist)
                cxy = inst.centroid[:, :2]
                seen = seen_sectors(cxy[order], np.asarray(m.trajectory, np.float64), cfg.view)
                radii = np.asarray(cfg.view_distances_m, np.float64)
                for j, u in enumerate(order):
                    todo = np.flatnonzero(~seen[j] & ~self._tried_mask(cxy[u]))
                    if not len(todo):
                        continue
                    th = sector_centre(todo, cfg.view.n_sectors)
                    pts = cxy[u][None, None, :] + radii[None, :, None] * np.stack([np.cos(th), np.sin(th)], 1)[:, None, :]
                    flat = pts.reshape(-1, 2)
                    iy, ix = g.world_to_cell(flat)
                    inb = g.in_bounds(iy, ix)
                    cost = np.full(len(flat), np.inf)
                    cost[inb] = np.where(reach[iy[inb], ix[inb]], dist[iy[inb], ix[inb]], np.inf)
                    if not np.isfinite(cost).any():
                        continue
                    k = int(np.argmin(cost))
                    sector = int(todo[k // len(radii)])
                    goal = flat[k].copy()
                    self.tried.append((cxy[u].copy(), sector))
                    self.last = {"mode": "instance", "instance_xy": cxy[u].copy(), "sector": sector,
                                 "disagreement": float(scores[u]), "seen_sectors": np.flatnonzero(seen[j]).tolist()}
                    return goal
        goal = self.frontier.pick(m.grid, robot, rng)
        self.last = {"mode": "frontier"}
        return None if goal is None else np.asarray(goal, float)
