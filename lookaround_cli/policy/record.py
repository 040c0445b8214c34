"""``sim record``: drive the simulator with a baseline goal picker through the Explorer and write a robot log.

The robot is driven by the same :class:`~.explorer.Explorer` as ``explore run`` (its maps, its
planner, its stepping); only the goal schedule differs. ``explore run`` hands the Explorer one
goal per macro-step (:func:`~.runner.run_episode`); ``sim record`` keeps the classic per-step
schedule of the goal-picker baselines (:func:`drive_per_step`): a new goal every
``goal_interval`` steps, and at once, up to ``max_repicks`` tries in the same step, when the
current one is reached or unreachable. The recorder maps occupancy only (no detector) and replans
on the live map at every step. The log is written by :class:`~lookaround_cli.sim.recorder.LogRecorder`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lookaround_cli import __version__
from lookaround_cli.core.robot import AgentState
from lookaround_cli.errors import InputError
from lookaround_cli.policy.baselines import BaselineConfig, make_goal_picker
from lookaround_cli.policy.config import ExplorerConfig
from lookaround_cli.policy.explorer import Explorer
from lookaround_cli.policy.goals import GoalSource, PickerGoals
from lookaround_cli.policy.interface import SensorFrame, SimBackend
from lookaround_cli.policy.planner import PlannerConfig
from lookaround_cli.sim.recorder import FORMATS, LogRecorder, Progress, RecordConfig, RecordSummary
from lookaround_cli.sim.scene import Scene
from lookaround_cli.sim.simulator import SimConfig


@dataclass
class PerStepRun:
    """What :func:`drive_per_step` did.

    Attributes:
        goals: every goal picked, (2,) each (m), in order.
        collisions: blocked motions.
    """

    goals: list[np.ndarray] = field(default_factory=list)
    collisions: int = 0


def drive_per_step(explorer: Explorer, source: GoalSource, rng: np.random.Generator, max_repicks: int = 3) -> PerStepRun:
    """Drive a reset ``explorer`` to the end of its episode with the per-step goal schedule.

    At each step: a new goal when there is none or the current one is ``goal_interval`` steps old;
    when the planner cannot move towards it (reached, unreachable, no goal), up to
    ``max_repicks`` new goals in the same step; without a movable goal the robot turns left.

    Args:
        explorer: the explorer, after :meth:`~.explorer.Explorer.reset`.
        source: the goal source.
        rng: random generator of the goal source.
        max_repicks: new goals tried in one step when the current one does not move the robot.

    Returns:
        The goals picked and the collisions.
    """
    assert explorer.map is not None, "call explorer.reset() first"
    run = PerStepRun()
    interval = explorer.config.goal_interval

    def pick() -> np.ndarray | None:
        assert explorer.map is not None
        g = source.choose(explorer.map, explorer.pose, rng)
        explorer.set_goal(g)
        if g is not None:
            run.goals.append(g)
        return g

    goal: np.ndarray | None = None
    since = 0  # steps driven towards ``goal``
    while not explorer.done:
        if goal is None or since >= interval:
            goal, since = pick(), 0
        action, status = explorer.next_action(goal)
        tries = 0
        while status != "moving" and tries < max_repicks:
            goal, since = pick(), 0
            if goal is None:
                break  # ``action`` is still the look-around turn
            action, status = explorer.next_action(goal)
            tries += 1
        since += 1
        run.collisions += int(explorer.act(action).collided)
    return run


def record(scene: Scene, out: Path | str, sim_config: SimConfig | None = None, config: RecordConfig | None = None,
           progress: Progress | None = None) -> RecordSummary:
    """Drive the agent with a goal picker through ``scene`` and record the run (``lookaround sim record``).

    Args:
        scene: the scene.
        out: output bag directory (``ros2``) or dataset folder (``dataset``).
        sim_config: simulator options (image size, noise, seed...).
        config: recording options.
        progress: ``progress(done, total)`` callback, once per frame.

    Returns:
        A summary.

    Raises:
        InputError: on bad options; OutputExistsError if ``out`` exists without ``overwrite``.
    """
    cfg = config or RecordConfig()
    if cfg.fmt not in FORMATS:
        raise InputError(f"unknown record.fmt {cfg.fmt!r}; choose one of: {', '.join(FORMATS)}")
    if cfg.steps < 1:
        raise InputError(f"record.steps must be at least 1, got {cfg.steps}")
    scfg = sim_config or SimConfig()
    planner = PlannerConfig(agent_radius_m=scfg.agent.radius_m, turn_deg=scfg.agent.turn_deg)
    source = PickerGoals(make_goal_picker(cfg.policy, BaselineConfig(planner=planner)))
    backend = SimBackend(scene, scfg)
    episode = cfg.episode or f"sim-{scene.meta.get('style', 'scene')}-{scene.meta.get('seed', 0)}-{cfg.policy}"
    meta = {"simulator": f"lookaround {__version__}", "scene": dict(scene.meta), "policy": cfg.policy,
            "steps": cfg.steps, "noise": scfg.noise, "pose_source": "simulator ground truth"}
    rec = LogRecorder(scene, backend.sim, Path(out), cfg, episode, meta)
    total = cfg.steps + 1

    def on_frame(frame: SensorFrame) -> None:
        assert frame.ground_truth is not None  # the simulator's observation (SimBackend)
        rec.add(frame.ground_truth, frame.state)
        if progress is not None:
            progress(len(rec.images), total)

    explorer = Explorer(backend, None, ExplorerConfig(goal_interval=cfg.goal_interval, episode_steps=cfg.steps, replan_every=1),
                        len(scene.classes), on_frame=on_frame)
    try:
        explorer.reset(AgentState(*cfg.start) if cfg.start is not None else None)
        run = drive_per_step(explorer, source, np.random.default_rng([scfg.seed, 2]))
        rec.close(cfg.policy, run.goals)
    except BaseException:
        rec.abort()
        raise
    assert explorer.map is not None
    return RecordSummary(rec.out, len(rec.images), len(rec.anns), run.collisions, explorer.map.path_length_m(),
                         explorer.map.explored_m2(), len(run.goals), rec.per_class())
