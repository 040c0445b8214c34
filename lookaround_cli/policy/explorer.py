"""The macro-step engine: a goal in, the planner drives the robot for up to N steps, maps updated.

One :class:`Explorer` serves the gymnasium environment (training), the online runner (``explore
run``), evaluation and ``sim record`` (:mod:`.record`, which keeps its per-step goal schedule on
:meth:`Explorer.next_action` / :meth:`Explorer.act`), so all goal policies (learned, random
goals, frontier) are driven the same way: at each decision point a goal is chosen; the planner
(:class:`~lookaround_cli.policy.planner.Planner`, on the robot's own occupancy grid) turns it into
forward/turn actions for at most ``goal_interval`` steps; the macro-step ends early when the goal
is reached or turns out unreachable (after at least one action, so every macro-step advances the
clock); the episode ends after ``episode_steps`` actions. Every frame goes into the robot's maps
(:class:`~.state.ExplorationMap`) through the online detector and the per-view cache.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.core.robot import Action, AgentState
from lookaround_cli.mapping.occupancy import OccupancyGrid
from lookaround_cli.mapping.voxel_map import VoxelObservation, observe_frame
from lookaround_cli.policy.config import ExplorerConfig
from lookaround_cli.policy.detectors import OnlineDetector, ViewCache, view_id_of, view_key
from lookaround_cli.policy.interface import ExplorationBackend, SensorFrame
from lookaround_cli.policy.planner import Planner, PlannerConfig, PlanStatus
from lookaround_cli.policy.state import ExplorationMap

FrameHook = Callable[[SensorFrame], None]

# Views per detector pass (Explorer.detect_batch): the compact detector takes about 16 CPU ms per
# 128x96 view in batches of 4-8 against 24 one at a time, with the same detections.
DETECT_BATCH = 8


def snapshot_grid(grid: OccupancyGrid) -> OccupancyGrid:
    """An independent copy of an occupancy grid (same version number)."""
    g = copy.copy(grid)
    g.origin = grid.origin.copy()
    g.obstacle_hits = grid.obstacle_hits.copy()
    g.explored = grid.explored.copy()
    g.collision = grid.collision.copy()
    return g


@dataclass
class MacroStep:
    """What one goal did.

    Attributes:
        goal: (2,) the goal (m) or None when the policy had none.
        target: (2,) the point actually driven to: the goal, or, when the goal was unreachable on
            the map, the reachable cell nearest to it (None without a goal).
        start: robot pose when the goal was set.
        steps: actions taken (1..goal_interval).
        status: ``budget`` (the N steps ran out), ``reached``, ``unreachable``, ``no-goal``.
        collisions: blocked motions.
    """

    goal: np.ndarray | None
    start: AgentState
    steps: int
    status: str
    collisions: int
    target: np.ndarray | None = None


@dataclass
class Timing:
    """Seconds spent per part (for benchmarks)."""

    sensor: float = 0.0
    detect: float = 0.0
    maps: float = 0.0
    plan: float = 0.0
    frames: int = 0
    detector_runs: int = 0

    def to_dict(self) -> dict[str, float]:
        return {"sensor_s": self.sensor, "detect_s": self.detect, "maps_s": self.maps, "plan_s": self.plan,
                "frames": self.frames, "detector_runs": self.detector_runs}


@dataclass
class EpisodeLog:
    """The decisions and per-step trace of an episode.

    Attributes:
        macro: the macro-steps in order.
        trace: per-step rows (step, stamp, pose, disagreement, explored...) when tracing.
    """

    macro: list[MacroStep] = field(default_factory=list)
    trace: list[dict] = field(default_factory=list)


class Explorer:
    """Drives a backend with goals and keeps the robot's maps.

    Args:
        backend: the simulator or robot.
        detector: the online detector; None maps occupancy only (no detections, an empty
            voxel map), as ``sim record`` drives.
        config: macro-step and map settings.
        num_classes: K.
        cache: per-view cache (None: detect every frame).
        on_frame: called with every frame (first one included), e.g. to write a log.
        trace: record a per-step trace with the disagreement total (costs one instance
            extraction per step).
        detect_batch: views per detector pass within a macro-step (1: each view when it is seen).
            Only detectors with a ``detect_many`` (checkpoints) are batched, and only without a
            trace or a frame hook: the planner reads the occupancy grid alone, so a macro-step's
            detections can join the voxel map at its end, in frame order, with the same result.
    """

    def __init__(self, backend: ExplorationBackend, detector: OnlineDetector | None, config: ExplorerConfig, num_classes: int,
                 cache: ViewCache | None = None, on_frame: FrameHook | None = None, trace: bool = False,
                 detect_batch: int = DETECT_BATCH) -> None:
        self.backend = backend
        self.detector = detector
        self.config = config
        self.num_classes = int(num_classes)
        self.cache = cache
        self.on_frame = on_frame
        self.trace_enabled = trace
        self.detect_batch = max(1, int(detect_batch))
        self._deferred: list[SensorFrame] = []  # frames of this macro-step whose detections wait for a batch
        self._defer = False
        self.planner = Planner(PlannerConfig(agent_radius_m=backend.agent_radius_m, turn_deg=backend.turn_deg,
                                             inflation_margin_m=config.inflation_margin_m))
        self.timing = Timing()
        self._plan_grid: OccupancyGrid | None = None
        self._since_replan = 0
        self.map: ExplorationMap | None = None
        self.frame: SensorFrame | None = None
        self.steps = 0
        self.log = EpisodeLog()

    # ------------------------------------------------------------------------ episode
    @property
    def state(self) -> AgentState:
        assert self.frame is not None, "call reset() first"
        return self.frame.state

    @property
    def pose(self) -> tuple[float, float, float]:
        s = self.state
        return (s.x, s.y, s.yaw)

    @property
    def done(self) -> bool:
        return self.steps >= self.config.episode_steps

    @property
    def steps_left(self) -> int:
        return max(self.config.episode_steps - self.steps, 0)

    def reset(self, start: AgentState | None = None, seed: int | None = None) -> SensorFrame:
        """Start an episode: new empty maps, the first frame observed."""
        t = time.perf_counter()
        frame = self.backend.reset(start, seed)
        self.timing.sensor += time.perf_counter() - t
        self.map = ExplorationMap(self.num_classes, self.config.map, self.config.occupancy, self.backend.floor_z,
                                  frame.state.xy, self.backend.agent_radius_m)
        self.planner.set_goal(None)
        self.steps = 0
        self.log = EpisodeLog()
        self._ingest(frame)
        return frame

    # ------------------------------------------------------------------------ frames
    def _view_key(self, frame: SensorFrame) -> tuple:
        cfg = self.config.detector
        return view_key(self.backend.scene_key, frame.T_world_cam, cfg.cache_xy_m, cfg.cache_yaw_deg)

    @property
    def _use_cache(self) -> bool:
        return self.cache is not None and bool(self.backend.scene_key)

    def _voxel_obs(self, frame: SensorFrame, dets: FrameDetections | None = None) -> VoxelObservation | None:
        """The frame's voxelised detections: from the cache, ``dets`` (detected in a batch) or the detector."""
        if self.detector is None:
            return None
        key = self._view_key(frame)
        if self._use_cache:
            hit = self.cache.get(key)  # type: ignore[union-attr]
            if hit is not None:
                return hit
        t = time.perf_counter()
        if dets is None:
            dets = self.detector.detect(frame, view_id_of(key))
            self.timing.detector_runs += 1
        if self.config.map_score_threshold > 0 and len(dets):  # the labeller's threshold (ExplorerConfig)
            dets = dets.select(dets.scores >= self.config.map_score_threshold)
        self.timing.detect += time.perf_counter() - t
        obs = observe_frame(frame.depth, self.backend.intrinsics, frame.T_world_cam, dets, self.config.map)
        if self._use_cache:
            self.cache.put(key, obs)  # type: ignore[union-attr]
        return obs

    def _flush_deferred(self) -> None:
        """Detect the deferred frames in one pass and add their detections to the voxel map, in frame order.

        The cache is consulted as if each frame had been detected when it was seen: a view already
        cached, or seen earlier in the batch, is not detected again.
        """
        frames, self._deferred = self._deferred, []
        if not frames:
            return
        assert self.map is not None and self.detector is not None
        t = time.perf_counter()
        run: list[int] = []
        keys: set[tuple] = set()
        for i, f in enumerate(frames):
            key = self._view_key(f)
            if not (self._use_cache and (key in self.cache or key in keys)):  # type: ignore[operator]
                run.append(i)
                keys.add(key)
        batch = {}
        if run:
            dets = self.detector.detect_many([frames[i] for i in run])  # type: ignore[attr-defined]
            batch = dict(zip(run, dets))
            self.timing.detector_runs += len(run)
        self.timing.detect += time.perf_counter() - t
        for i, f in enumerate(frames):
            vo = self._voxel_obs(f, batch.get(i))  # a cached view evicted meanwhile is detected alone
            if vo is not None:
                self.map.add_voxel_observation(vo)
        self.timing.maps += time.perf_counter() - t

    def _ingest(self, frame: SensorFrame) -> None:
        assert self.map is not None
        t = time.perf_counter()
        s = frame.state
        if self._defer:
            self._deferred.append(frame)
            self.map.add_frame(frame.depth, self.backend.intrinsics, frame.T_world_cam, (s.x, s.y, s.yaw), None)
            self.timing.maps += time.perf_counter() - t
            if len(self._deferred) >= self.detect_batch:
                self._flush_deferred()
        else:
            vo = self._voxel_obs(frame)
            self.map.add_frame(frame.depth, self.backend.intrinsics, frame.T_world_cam, (s.x, s.y, s.yaw), vo)
            self.timing.maps += time.perf_counter() - t
        self.timing.frames += 1
        self.frame = frame
        if self.trace_enabled:
            self.log.trace.append({"step": self.steps, "stamp_ns": int(frame.stamp_ns), "x": s.x, "y": s.y, "yaw": s.yaw,
                                   "disagreement": self.map.disagreement_total(),
                                   "explored_m2": self.map.explored_m2(), "instances": len(self.map.instances())})
        if self.on_frame is not None:
            self.on_frame(frame)

    # ------------------------------------------------------------------------ driving
    def _refresh_plan_map(self) -> None:
        """Give the planner a fresh copy of the map (it replans on it)."""
        assert self.map is not None
        self._plan_grid = snapshot_grid(self.map.grid)
        self._since_replan = 0
        self.planner.set_goal(self.planner.goal)  # drop the cached distance field

    def set_goal(self, goal: np.ndarray | None) -> None:
        """Give the planner a new goal (2,) (m), or None; the next plan starts from the live map."""
        self.planner.set_goal(goal)
        self._plan_grid = None

    def next_action(self, goal: np.ndarray | None) -> tuple[Action, str]:
        """The planner's action towards the goal last given to :meth:`set_goal`, and its status.

        Args:
            goal: that goal (2,) (m), or None (no goal: the robot looks around).

        Returns:
            The action and ``moving``; or ``TURN_LEFT`` (look around) and ``no-goal`` (``goal``
            is None), ``reached`` or ``unreachable``.
        """
        if goal is None:
            return Action.TURN_LEFT, "no-goal"
        assert self.map is not None
        s = self.state
        t = time.perf_counter()
        if self.config.replan_every <= 1:
            grid = self.map.grid
        else:
            if self._plan_grid is None or self._since_replan >= self.config.replan_every:
                self._refresh_plan_map()
            assert self._plan_grid is not None
            grid = self._plan_grid
            self._since_replan += 1
        res = self.planner.plan(grid, s.x, s.y, s.yaw)
        self.timing.plan += time.perf_counter() - t
        if res.status != PlanStatus.MOVING:
            return Action.TURN_LEFT, res.status.value
        return res.action, "moving"

    def nearest_reachable(self, goal: np.ndarray) -> np.ndarray | None:
        """The cell the robot can reach on its map that is closest (straight line) to ``goal``."""
        from lookaround_cli.policy.baselines import reachable_distance

        assert self.map is not None
        g = self.map.grid
        dist, _ = reachable_distance(g, self.state.xy, self.planner.config)
        ok = np.isfinite(dist)
        if not ok.any():
            return None
        iy, ix = np.nonzero(ok)
        c = g.cell_to_world(iy, ix)
        k = int(np.argmin(np.sum((c - goal[None, :]) ** 2, axis=1)))
        return c[k]

    def drive(self, goal: np.ndarray | None, max_steps: int | None = None) -> MacroStep:
        """Drive towards ``goal`` for at most ``max_steps`` (default ``goal_interval``) actions.

        A goal the planner cannot reach on the robot's map (inside an obstacle, behind a wall
        that has been seen) is replaced by the reachable cell nearest to it (``target``). With
        no goal, or a goal already reached, the robot turns once in place (looking around) and
        the macro-step ends. The episode's step budget is never exceeded.

        Args:
            goal: (2,) world goal (m) or None.
            max_steps: step limit of this macro-step.

        Returns:
            What happened.
        """
        assert self.map is not None, "call reset() first"
        budget = min(self.config.goal_interval if max_steps is None else int(max_steps), self.steps_left)
        g = None if goal is None else np.asarray(goal, np.float64).reshape(2)
        self.set_goal(g)
        start = self.state
        self._defer = (self.detect_batch > 1 and hasattr(self.detector, "detect_many") and not self.trace_enabled
                       and self.on_frame is None)
        try:
            status, taken, bumps, target = self._drive_steps(budget, g)
            self._flush_deferred()
        finally:
            self._defer = False
            self._deferred = []
        ms = MacroStep(g, start, taken, status, bumps, target)
        self.log.macro.append(ms)
        return ms

    def _drive_steps(self, budget: int, target: np.ndarray | None) -> tuple[str, int, int, np.ndarray | None]:
        """The action loop of :meth:`drive`: (status, actions taken, collisions, final target)."""
        status, taken, bumps = "budget", 0, 0
        for k in range(budget):
            action, st = self.next_action(target)
            if st == "unreachable" and k == 0 and target is not None:
                t = time.perf_counter()
                near = self.nearest_reachable(target)
                self.timing.plan += time.perf_counter() - t
                if near is not None and np.linalg.norm(near - self.state.xy) > self.planner.config.goal_radius_m:
                    target = near
                    self.set_goal(target)
                    action, st = self.next_action(target)
            if st != "moving" and k > 0:
                status = st
                break
            frame = self.act(action)
            taken += 1
            bumps += int(frame.collided)
            if st != "moving":
                status = st
                break
        return status, taken, bumps, target

    def act(self, action: Action) -> SensorFrame:
        """Apply one action: the backend moves, a blocked motion marks the cells ahead, the new frame is mapped.

        Returns:
            The new frame.
        """
        assert self.map is not None, "call reset() first"
        before = self.state
        t = time.perf_counter()
        frame = self.backend.step(action)
        self.timing.sensor += time.perf_counter() - t
        self.steps += 1
        if frame.collided:
            self.map.mark_collision(frame.state.xy, before.yaw)
            self._plan_grid = None
        self._ingest(frame)
        return frame
