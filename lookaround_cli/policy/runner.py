"""Running goal policies: online in the simulator (writing a robot log) and batch evaluation.

:func:`run_online` drives the simulator with a goal source through the :class:`~.explorer.Explorer`
and writes exactly what ``lookaround sim record`` writes (it uses the recorder's own writer: a
ROS 2 MCAP bag with ``ground_truth.json`` and ``trajectory.png``, or a dataset folder), so
``ingest``/``label``/``finetune`` follow unchanged; the exploration extras go to ``LOG/explore/``:

    explore/topdown.png     the robot's explored map with path and goals | final disagreement map
    explore/trace.csv       per step: step, stamp_ns, x, y, yaw, disagreement (sum of H_t),
                            explored_m2, instances
    explore/trace.png       the disagreement and explored-area trace, decision points marked
    explore/decisions.json  per goal: step, robot pose, goal, status, steps, reward
    explore/summary.json    final numbers and settings

:func:`evaluate` runs several goal sources over the same scenes, start poses and sensor noise and
returns per-episode metrics (the model card's table).
"""

from __future__ import annotations

import csv
import io
import math
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from lookaround_cli import __version__
from lookaround_cli.config_file import to_jsonable
from lookaround_cli.core.robot import AgentState
from lookaround_cli.errors import InputError
from lookaround_cli.io.atomic import write_bytes_atomic, write_json_atomic
from lookaround_cli.policy.config import ExplorerConfig, RewardConfig, SensorConfig
from lookaround_cli.policy.detectors import ViewCache
from lookaround_cli.policy.env import make_sim_explorer
from lookaround_cli.policy.explorer import Explorer
from lookaround_cli.policy.goals import GoalSource
from lookaround_cli.policy.pictures import save_episode_picture, save_trace_picture
from lookaround_cli.policy.rewards import RewardTracker

Progress = Callable[[int, int], None]


@dataclass
class Decision:
    """One goal decision: when, from where, which goal, and what it did."""

    step: int
    pose: tuple[float, float, float]
    goal: tuple[float, float] | None
    status: str
    steps: int
    reward: float


@dataclass
class EpisodeResult:
    """One episode of one goal source.

    Attributes:
        policy: goal-source name.
        scene: scene key.
        episode: episode index.
        metrics: final map numbers (disagreement, explored_m2, instances, ...).
        decisions: the goals chosen.
        trace: per-step rows when traced.
        wall_s: seconds.
    """

    policy: str
    scene: str
    episode: int
    metrics: dict[str, float]
    decisions: list[Decision] = field(default_factory=list)
    trace: list[dict] = field(default_factory=list)
    wall_s: float = 0.0


def run_episode(explorer: Explorer, source: GoalSource, rng: np.random.Generator, reward: RewardConfig,
                start: AgentState | None = None, seed: int | None = None,
                progress: Progress | None = None) -> list[Decision]:
    """Reset ``explorer`` and drive one whole episode with ``source``'s goals.

    Returns:
        The decisions (goals) in order.
    """
    explorer.reset(start, seed)
    if hasattr(source, "reset"):
        source.reset()
    tracker = RewardTracker(reward)
    assert explorer.map is not None
    tracker.reset(explorer.map)
    out: list[Decision] = []
    total = explorer.config.episode_steps
    while not explorer.done:
        pose, step = explorer.pose, explorer.steps
        goal = source.choose(explorer.map, pose, rng)
        ms = explorer.drive(goal)
        r = tracker.reward(explorer.map)
        out.append(Decision(step, pose, None if goal is None else (float(goal[0]), float(goal[1])), ms.status, ms.steps, r))
        if progress is not None:
            progress(explorer.steps, total)
    return out


def _write_extras(folder: Path, explorer: Explorer, decisions: list[Decision], title: str, summary: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    assert explorer.map is not None
    save_episode_picture(explorer.map, [(None if d.goal is None else np.array(d.goal), d.pose[:2]) for d in decisions],
                         folder / "topdown.png", title)
    trace = explorer.log.trace
    buf = io.StringIO()
    cols = ["step", "stamp_ns", "x", "y", "yaw", "disagreement", "explored_m2", "instances"]
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    for r in trace:
        w.writerow({k: (round(v, 5) if isinstance(v, float) else v) for k, v in r.items() if k in cols})
    write_bytes_atomic(folder / "trace.csv", buf.getvalue().encode())
    save_trace_picture(trace, [d.step for d in decisions], folder / "trace.png", title)
    write_json_atomic(folder / "decisions.json", [to_jsonable(d) for d in decisions])
    write_json_atomic(folder / "summary.json", summary)


def run_online(scene: Any, scene_key: str, out: Path | str, source: GoalSource, config: ExplorerConfig,
               sim_config: Any, fmt: str = "ros2", compressed: bool = False, overwrite: bool = False,
               start: tuple[float, float, float] | None = None, episode: str | None = None,
               progress: Progress | None = None) -> dict[str, Any]:
    """Drive the simulator with ``source`` for ``config.episode_steps`` steps and write a log.

    Args:
        scene: the scene.
        scene_key: its name.
        out: log folder (ROS 2 bag directory, or a dataset folder with ``fmt="dataset"``).
        source: the goal source.
        config: explorer settings (``episode_steps`` = the run's steps).
        sim_config: :class:`~lookaround_cli.sim.simulator.SimConfig` (image size, noise, seed).
        fmt: ``ros2`` or ``dataset`` (as ``sim record --format``).
        compressed: JPEG colour / PNG depth CompressedImage messages (ros2).
        overwrite: replace an existing output.
        start: start pose (x, y, yaw); default random (seeded).
        episode: episode name.
        progress: ``progress(steps, total)``.

    Returns:
        The summary written to ``explore/summary.json``.

    Raises:
        InputError, OutputExistsError: bad options or an existing output.
    """
    from lookaround_cli.policy.detectors import make_online_detector
    from lookaround_cli.policy.interface import SensorFrame, SimBackend
    from lookaround_cli.sim.recorder import FORMATS, LogRecorder, RecordConfig

    if fmt not in FORMATS:
        raise InputError(f"unknown record.fmt {fmt!r}; choose one of: {', '.join(FORMATS)}")
    out = Path(out)
    backend = SimBackend(scene, sim_config, scene_key=scene_key, color=True)
    detector = make_online_detector(config.detector, scene.instance_class_lut(), len(scene.classes), backend.intrinsics,
                                    tuple(scene.classes), scene, min_score=config.map_score_threshold)
    ep_name = episode or f"sim-{scene.meta.get('style', 'scene')}-{scene.meta.get('seed', 0)}-{source.name}"
    rcfg = RecordConfig(steps=config.episode_steps, policy=source.name, goal_interval=config.goal_interval, fmt=fmt,
                        compressed=compressed, episode=ep_name, overwrite=overwrite)
    source_meta = {"simulator": f"lookaround {__version__}", "scene": dict(scene.meta), "policy": source.name,
                   "steps": config.episode_steps, "noise": sim_config.noise, "pose_source": "simulator ground truth",
                   "explore": {"detector": config.detector.spec, "goal_interval": config.goal_interval}}
    rec = LogRecorder(scene, backend.sim, out, rcfg, ep_name, source_meta)
    cache = ViewCache(config.detector.cache_max_views) if config.detector.cache else None

    def on_frame(frame: SensorFrame) -> None:
        assert frame.ground_truth is not None  # the simulator's observation (SimBackend)
        rec.add(frame.ground_truth, frame.state)

    explorer = Explorer(backend, detector, config, len(scene.classes), cache, on_frame=on_frame, trace=True)
    seed = int(sim_config.seed)
    t0 = time.time()
    try:
        decisions = run_episode(explorer, source, np.random.default_rng([seed, 2]), config.reward,
                                AgentState(*start) if start is not None else None, seed, progress)
        rec.close(source.name, [np.array(d.goal) for d in decisions if d.goal is not None])
    except BaseException:
        rec.abort()
        raise
    assert explorer.map is not None
    m = explorer.map.metrics()
    summary = {"policy": source.name, "scene": scene_key, "frames": len(rec.images), "steps": explorer.steps,
               "goals": len(decisions), "ground_truth_masks": len(rec.anns), "wall_s": round(time.time() - t0, 2),
               **{k: round(v, 4) for k, v in m.items()}, "explorer": to_jsonable(config),
               "sim": to_jsonable(sim_config)}
    _write_extras(out / "explore", explorer, decisions, f"{source.name} in {scene_key}", summary)
    return summary


# ----------------------------------------------------------------------------------- evaluation


def episode_seed(scene_key: str, episode: int, base: int = 0) -> int:
    """The seed of an evaluation episode (the same for every policy)."""
    return (zlib.crc32(f"{scene_key}#{episode}#{base}".encode()) & 0x7FFFFFFF)


def evaluate(sources: dict[str, Callable[[], GoalSource]], scenes: list[Any], episodes: int, config: ExplorerConfig,
             sensor: SensorConfig, scene_cache_dir: str | None = None, seed: int = 0,
             progress: Progress | None = None) -> list[EpisodeResult]:
    """Run every goal source for ``episodes`` episodes in every scene.

    Every source gets the same start poses and sensor-noise seeds (per scene and episode), and
    its own detection cache (so caches never leak between policies).

    Args:
        sources: name -> factory of a fresh goal source.
        scenes: :class:`~.scenes.SceneRef` list.
        episodes: episodes per scene.
        config: explorer settings.
        sensor: camera settings.
        scene_cache_dir: where generated scenes are kept.
        seed: base seed.
        progress: ``progress(done_episodes, total_episodes)``.

    Returns:
        One result per (source, scene, episode).
    """
    results: list[EpisodeResult] = []
    total = len(sources) * len(scenes) * episodes
    done = 0
    loaded = [(ref.key, ref.load(Path(scene_cache_dir) if scene_cache_dir else None)) for ref in scenes]
    starts: dict[tuple[str, int], AgentState] = {}
    for key, scene in loaded:
        rng = np.random.default_rng(episode_seed(key, -1, seed))
        from lookaround_cli.sim.agent import AgentConfig

        pts = scene.nav.sample(rng, AgentConfig().radius_m, episodes)
        for e in range(episodes):
            starts[(key, e)] = AgentState(float(pts[e][0]), float(pts[e][1]), float(rng.uniform(-math.pi, math.pi)))
    for name, factory in sources.items():
        for key, scene in loaded:
            cache = ViewCache(config.detector.cache_max_views) if config.detector.cache else None
            ex = make_sim_explorer(scene, key, config, sensor, cache)
            for e in range(episodes):
                src = factory()
                s = episode_seed(key, e, seed)
                t0 = time.time()
                dec = run_episode(ex, src, np.random.default_rng([s, 2]), config.reward, starts[(key, e)], s)
                assert ex.map is not None
                results.append(EpisodeResult(name, key, e, ex.map.metrics(), dec, [], time.time() - t0))
                done += 1
                if progress is not None:
                    progress(done, total)
    return results


def summarise(results: list[EpisodeResult]) -> dict[str, dict[str, float]]:
    """Per-policy mean and standard deviation of the main metrics."""
    out: dict[str, dict[str, float]] = {}
    keys = ("disagreement", "disagreement_m2", "explored_m2", "instances", "seal_voxels", "inconsistent_voxels", "path_m")
    for name in dict.fromkeys(r.policy for r in results):
        rows = [r for r in results if r.policy == name]
        d: dict[str, float] = {"episodes": float(len(rows))}
        for k in keys:
            v = np.array([r.metrics.get(k, np.nan) for r in rows], float)
            d[k] = float(np.nanmean(v))
            d[k + "_std"] = float(np.nanstd(v))
        d["wall_s"] = float(np.mean([r.wall_s for r in rows]))
        out[name] = d
    return out


def markdown_table(summary: dict[str, dict[str, float]]) -> str:
    """The evaluation table in Markdown."""
    lines = ["| policy | episodes | disagreement, sum of H_T (nats x 5 cm cells) | disagreement (nats x m^2) | explored area (m^2) | instances | path (m) |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for name, d in summary.items():
        lines.append(f"| {name} | {int(d['episodes'])} | {d['disagreement']:.0f} ± {d['disagreement_std']:.0f} | "
                     f"{d['disagreement_m2']:.2f} ± {d['disagreement_m2_std']:.2f} | {d['explored_m2']:.1f} ± {d['explored_m2_std']:.1f} | "
                     f"{d['instances']:.1f} | {d['path_m']:.1f} |")
    return "\n".join(lines) + "\n"


def write_evaluation(results: list[EpisodeResult], out: Path | str, meta: dict[str, Any]) -> dict[str, Any]:
    """Write ``evaluation.json`` (per episode + summary) and ``evaluation.md`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(results)
    doc = {"meta": meta, "summary": summary,
           "episodes": [{"policy": r.policy, "scene": r.scene, "episode": r.episode, "wall_s": round(r.wall_s, 2),
                         **{k: round(v, 4) for k, v in r.metrics.items()}} for r in results]}
    write_json_atomic(out / "evaluation.json", doc)
    write_bytes_atomic(out / "evaluation.md", markdown_table(summary).encode())
    return doc


def with_steps(config: ExplorerConfig, steps: int) -> ExplorerConfig:
    """A copy of ``config`` with another episode length."""
    return replace(config, episode_steps=int(steps))
