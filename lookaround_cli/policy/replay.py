"""Replay: feed a recorded dataset (and its detections) through the robot's maps and a goal policy.

Frame by frame, each episode of the dataset is added to the same maps the online policy builds
(:class:`~.state.ExplorationMap`: occupancy from depth, the semantic voxel map from the cached
detections); every ``goal_interval`` frames the goal source is asked which goal it would choose
from there. Nothing moves: the recording's own path is kept, so this shows what a policy thinks
of a user's recording. Outputs in ``OUT``::

    trace.csv                  per frame: episode, frame, stamp_ns, x, y, yaw, disagreement
                               (sum of H_t), explored_m2, instances
    goals.json                 per decision point: episode, frame, stamp_ns, pose, goal (and, for
                               greedy-disagreement, the reason: target instance, bearing sector)
    EPISODE_topdown.png        explored map + path + goals | final disagreement map
    EPISODE_trace.png          disagreement and explored area over the frames
    observations/EPISODE_NNNNNN.png   the policy's input at decision points (learned policies)
    summary.json               per-episode final numbers, floor height used, settings
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from lookaround_cli.config_file import to_jsonable
from lookaround_cli.errors import InputError
from lookaround_cli.io.atomic import write_bytes_atomic, write_json_atomic
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.mapping.voxel_map import observe_frame
from lookaround_cli.policy.config import ExplorerConfig
from lookaround_cli.policy.goals import GoalSource, LearnedGoals
from lookaround_cli.policy.pictures import observation_picture, save_episode_picture, save_trace_picture
from lookaround_cli.policy.state import ExplorationMap, yaw_of_camera

Progress = Callable[[int, int], None]


def pick_detections(ds: Dataset, name: str | None) -> str:
    """The detections name to use: ``name``, or the only cache the dataset has.

    Raises:
        InputError: none or several caches and no name.
    """
    if name:
        return name
    have = sorted(p.parent.name for p in (ds.root / "detections").glob("*/meta.json"))
    if len(have) == 1:
        return have[0]
    if not have:
        raise InputError(f"{ds.root}: no detections; run `lookaround detect {ds.root} --detector NAME --weights ...` first")
    raise InputError(f"{ds.root}: several detections ({', '.join(have)}); choose one with `detections`")


def estimate_floor_z(ds: Dataset, indices: list[int], max_frames: int = 12, percentile: float = 2.0) -> float:
    """Floor height (m, world z): a low percentile of the back-projected depth of a few frames.

    The floor is the lowest large surface a forward-looking robot camera sees; world z is up
    (DESIGN.md). Returns the camera height minus 1 m when no depth is valid.
    """
    zs = []
    for i in indices[:: max(len(indices) // max_frames, 1)][:max_frames]:
        d = ds.load_depth(i)
        intr = ds.intrinsics(i)
        v, u = np.nonzero((d > 0.2) & (d < 6.0))
        if not len(v):
            continue
        s = slice(None, None, max(len(v) // 4000, 1))
        z = d[v[s], u[s]].astype(np.float64)
        pc = np.stack([(u[s] - intr.cx) / intr.fx * z, (v[s] - intr.cy) / intr.fy * z, z], 1)
        T = ds.records[i].T_world_cam
        zs.append((pc @ T[:3, :3].T + T[:3, 3])[:, 2])
    if not zs:
        return float(ds.records[indices[0]].T_world_cam[2, 3]) - 1.0
    return float(np.percentile(np.concatenate(zs), percentile))


def _reason(source: GoalSource) -> dict[str, Any]:
    """Why a goal source chose its last goal, when it says (greedy-disagreement: target instance, sector)."""
    last = getattr(source, "last", None)
    if not isinstance(last, dict) or not last:
        return {}
    return {"reason": {k: (np.round(np.asarray(v, float), 4).tolist() if isinstance(v, np.ndarray) else
                           (round(v, 4) if isinstance(v, float) else v)) for k, v in last.items()}}


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "episode"


def replay(dataset: Path | str, source: GoalSource, out: Path | str, config: ExplorerConfig,
           detections: str | None = None, floor_z: float | None = None, rng_seed: int = 0,
           max_observation_pictures: int = 40, progress: Progress | None = None) -> dict[str, Any]:
    """Replay a dataset through the maps and ask ``source`` for goals at every decision point.

    Args:
        dataset: dataset folder.
        source: the goal source.
        out: output folder.
        config: map, observation and goal-interval settings (``goal_interval`` counts frames).
        detections: name of the dataset's detections (default: its only one).
        floor_z: floor height in the world frame (m); default: estimated from the depth.
        rng_seed: seed of random goal sources.
        max_observation_pictures: at most this many observation pictures (learned policies).
        progress: ``progress(frames_done, frames_total)``.

    Returns:
        The summary written to ``summary.json``.

    Raises:
        InputError: a missing/incomplete detections cache or one that does not match the dataset.
    """
    from lookaround_cli.detection.cache import DetectionCache

    from lookaround_cli.geometry.up_axis import z_up_view

    ds = Dataset(dataset)
    if len(ds) == 0:
        raise InputError(f"{ds.root}: the dataset has no frames")
    if floor_z is None:  # a floor estimated from depth needs a z-up world (a given floor_z is in the file's world)
        ds, _ = z_up_view(ds)
    name = pick_detections(ds, detections)
    cache = DetectionCache.open(ds, name)
    if len(cache) != len(ds):
        raise InputError(f"{cache.root}: has {len(cache)} frames, the dataset {len(ds)}; rerun `lookaround detect`")
    K = len(cache.class_names)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(rng_seed)
    trace_rows: list[dict] = []
    goal_rows: list[dict] = []
    episodes: dict[str, dict[str, Any]] = {}
    n_pics = 0
    done = 0
    for ep in ds.episodes:
        idx = [r.index for r in ds.records if r.episode == ep]
        if hasattr(source, "reset"):
            source.reset()
        fz = float(floor_z) if floor_z is not None else estimate_floor_z(ds, idx)
        T0 = ds.records[idx[0]].T_world_cam
        m = ExplorationMap(K, config.map, config.occupancy, fz, T0[:2, 3])
        decisions: list[tuple[np.ndarray | None, tuple[float, float]]] = []
        steps_at: list[int] = []
        ep_trace: list[dict] = []
        for k, i in enumerate(idx):
            fr = ds.iter_frames(rgb=False, indices=[i])
            frame = next(fr)
            T = frame.T_world_cam
            pose = (float(T[0, 3]), float(T[1, 3]), yaw_of_camera(T))
            dets = cache[i]
            if dets.class_probs.shape[1] != K + 1:
                raise InputError(f"{cache.root}: frame {i} has {dets.class_probs.shape[1]} class columns, expected {K + 1}")
            if config.map_score_threshold > 0 and len(dets):  # the online map's (and labeller's) threshold
                dets = dets.select(dets.scores >= config.map_score_threshold)
            depth = frame.depth
            assert depth is not None  # iter_frames loads depth unless told not to
            vo = observe_frame(depth, frame.intrinsics, T, dets, config.map)
            m.add_frame(depth, frame.intrinsics, T, pose, vo)
            row: dict[str, Any] = {"episode": ep, "frame": i, "stamp_ns": int(frame.stamp_ns), "x": pose[0], "y": pose[1], "yaw": pose[2],
                   "step": k, "disagreement": m.disagreement_total(), "explored_m2": m.explored_m2(),
                   "instances": len(m.instances())}
            trace_rows.append(row)
            ep_trace.append(row)
            if k % config.goal_interval == 0:
                goal = source.choose(m, pose, rng)
                decisions.append((goal, pose[:2]))
                steps_at.append(k)
                goal_rows.append({"episode": ep, "frame": i, "stamp_ns": int(frame.stamp_ns),
                                  "pose": [round(v, 4) for v in pose],
                                  "goal": None if goal is None else [round(float(goal[0]), 4), round(float(goal[1]), 4)],
                                  "disagreement": round(row["disagreement"], 4),
                                  **_reason(source)})
                if isinstance(source, LearnedGoals) and source.last_obs is not None and n_pics < max_observation_pictures:
                    import cv2

                    (out / "observations").mkdir(exist_ok=True)
                    ok, png = cv2.imencode(".png", cv2.cvtColor(observation_picture(source.last_obs), cv2.COLOR_RGB2BGR))
                    write_bytes_atomic(out / "observations" / f"{_safe(ep)}_{i:06d}.png", png.tobytes())
                    n_pics += 1
            done += 1
            if progress is not None:
                progress(done, len(ds))
        title = f"replay of {ds.root.name} / {ep} with {source.name}"
        save_episode_picture(m, decisions, out / f"{_safe(ep)}_topdown.png", title)
        save_trace_picture(ep_trace, steps_at, out / f"{_safe(ep)}_trace.png", title)
        episodes[ep] = {"frames": len(idx), "decisions": len(decisions), "floor_z": round(fz, 4),
                        **{k: round(v, 4) for k, v in m.metrics().items()}}
    buf = io.StringIO()
    cols = ["episode", "frame", "stamp_ns", "x", "y", "yaw", "disagreement", "explored_m2", "instances"]
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    for r in trace_rows:
        w.writerow({k: (round(v, 5) if isinstance(v, float) else v) for k, v in r.items()})
    write_bytes_atomic(out / "trace.csv", buf.getvalue().encode())
    write_json_atomic(out / "goals.json", goal_rows)
    summary = {"dataset": str(ds.root), "detections": name, "policy": source.name, "frames": len(ds),
               "episodes": episodes, "config": to_jsonable(config)}
    write_json_atomic(out / "summary.json", summary)
    return summary
