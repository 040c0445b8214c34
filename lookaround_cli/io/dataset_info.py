"""Summary and sanity warnings of a canonical dataset, for ``lookaround info``.

:func:`summarize_dataset` returns a plain JSON-serialisable dict; :func:`dataset_warnings` turns
it into one-line warnings about likely ingest mistakes (wrong depth scale, poses that never move,
time gaps, stamps going backwards, rotations that are not rotations);
:func:`format_dataset_summary` renders it as a rich table.
"""

from __future__ import annotations

import numpy as np
from rich.table import Table
from rich.text import Text

from lookaround_cli.io.dataset import Dataset

# Warning thresholds (documented in dataset_warnings).
DEPTH_MEDIAN_TOO_LARGE_M = 50.0
DEPTH_MEDIAN_TOO_SMALL_M = 0.05
DEPTH_MEDIAN_INDOOR_MAX_M = 8.0
DEPTH_VALID_MIN_SHARE = 0.3
GAP_FACTOR = 10.0
GAP_MIN_S = 1.0
ORTHONORMAL_TOL = 1e-4
STATIC_TOL_M = 1e-6
STATIC_TOL_RAD = 1e-6


def _episode_runs(episodes: list[str]) -> np.ndarray:
    """(N,) int run id, incrementing where the episode changes between consecutive frames."""
    if not episodes:
        return np.zeros(0, dtype=np.int64)
    return np.concatenate([[0], np.cumsum([a != b for a, b in zip(episodes[:-1], episodes[1:])])]).astype(np.int64)


def _time_summary(stamps: np.ndarray, runs: np.ndarray) -> dict:
    """Stamps (ns) -> span, median interval, gaps and backward steps, within episode runs."""
    out: dict = {"start_ns": None, "end_ns": None, "duration_s": 0.0, "median_interval_s": None,
                 "max_interval_s": None, "gaps": [], "backward_steps": 0, "repeated_stamps": 0}
    if len(stamps) == 0:
        return out
    out["start_ns"], out["end_ns"] = int(stamps.min()), int(stamps.max())
    out["duration_s"] = (out["end_ns"] - out["start_ns"]) * 1e-9
    same = runs[1:] == runs[:-1]
    dt = np.diff(stamps)[same] * 1e-9
    idx = np.flatnonzero(same) + 1  # frame index after each interval
    if dt.size == 0:
        return out
    out["backward_steps"] = int(np.count_nonzero(dt < 0))
    out["repeated_stamps"] = int(np.count_nonzero(dt == 0))
    out["first_backward_frame"] = int(idx[dt < 0][0]) if out["backward_steps"] else None
    fwd = dt[dt > 0]
    if fwd.size:
        med = float(np.median(fwd))
        out["median_interval_s"], out["max_interval_s"] = med, float(fwd.max())
        big = np.flatnonzero((dt > GAP_FACTOR * med) & (dt > GAP_MIN_S))
        out["gaps"] = [{"frame": int(idx[k]), "gap_s": float(dt[k])} for k in big[np.argsort(-dt[big])][:5]]
        out["gap_count"] = int(big.size)
    return out


def _trajectory_summary(poses: np.ndarray, runs: np.ndarray) -> dict:
    """(N, 4, 4) poses -> path length, rotation travelled, extent, static flag, orthonormality."""
    out: dict = {"length_m": 0.0, "rotation_deg": 0.0, "extent_m": [0.0, 0.0, 0.0], "static": False,
                 "max_orthonormal_error": 0.0, "non_orthonormal": 0}
    if len(poses) == 0:
        return out
    R, t = poses[:, :3, :3], poses[:, :3, 3]
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    out["max_orthonormal_error"] = float(err.max())
    out["non_orthonormal"] = int(np.count_nonzero((err > ORTHONORMAL_TOL) | (det < 0)))
    out["extent_m"] = [float(x) for x in (t.max(axis=0) - t.min(axis=0))]
    if len(poses) < 2:
        return out
    same = runs[1:] == runs[:-1]
    step = np.linalg.norm(np.diff(t, axis=0), axis=1)[same]
    # Relative rotation angle between consecutive frames: trace(R_a^T R_b) = 1 + 2 cos(theta).
    tr = np.einsum("nji,nji->n", R[:-1], R[1:])[same]
    ang = np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))
    out["length_m"] = float(step.sum())
    out["rotation_deg"] = float(np.degrees(ang.sum()))
    dev_t = np.abs(t - t[0]).max()
    dev_R = np.abs(R - R[0]).max()
    out["static"] = bool(dev_t < STATIC_TOL_M and dev_R < STATIC_TOL_RAD)
    return out


def _depth_summary(ds: Dataset, n_frames: int, step: int) -> dict:
    """Depth statistics over up to ``n_frames`` evenly spread frames, every ``step``-th pixel."""
    n = len(ds)
    if n == 0:
        return {"sampled_frames": 0}
    idx = np.unique(np.rint(np.linspace(0, n - 1, min(n_frames, n))).astype(int))
    vals, total = [], 0
    for i in idx:
        d = ds.load_depth(int(i))[::step, ::step]
        total += d.size
        vals.append(d[np.isfinite(d) & (d > 0)])
    v = np.concatenate(vals) if vals else np.zeros(0, np.float32)
    out = {"sampled_frames": int(len(idx)), "valid_share": float(v.size / total) if total else 0.0}
    if v.size:
        p = np.percentile(v, [0, 5, 50, 95, 100])
        out.update(min_m=float(p[0]), p5_m=float(p[1]), median_m=float(p[2]), p95_m=float(p[3]), max_m=float(p[4]))
    return out


def summarize_dataset(ds: Dataset, depth_frames: int = 20, depth_pixel_step: int = 4) -> dict:
    """Summarise a dataset for ``lookaround info``.

    Args:
        ds: the dataset.
        depth_frames: frames sampled (evenly) for depth statistics.
        depth_pixel_step: pixel subsampling step of those frames.

    Returns:
        JSON-serialisable dict with ``root``, ``frames``, ``episodes`` (name -> frame count),
        ``cameras`` (name -> intrinsics dict), ``time`` (start/end ns, duration s, median and max
        interval s, ``gaps`` [{frame, gap_s}], ``backward_steps``, ``repeated_stamps``),
        ``trajectory`` (``length_m``, ``rotation_deg``, ``extent_m`` [3], ``static``,
        ``max_orthonormal_error``, ``non_orthonormal``), ``depth`` (``sampled_frames``,
        ``valid_share``, ``min_m``, ``p5_m``, ``median_m``, ``p95_m``, ``max_m``), ``source``,
        ``created_by``.
    """
    episodes = [r.episode for r in ds.records]
    runs = _episode_runs(episodes)
    counts: dict[str, int] = {}
    for e in episodes:
        counts[e] = counts.get(e, 0) + 1
    return {
        "root": str(ds.root),
        "frames": len(ds),
        "episodes": counts,
        "cameras": {k: v.to_dict() for k, v in ds.cameras.items()},
        "time": _time_summary(ds.stamps_ns(), runs),
        "trajectory": _trajectory_summary(ds.poses(), runs),
        "depth": _depth_summary(ds, depth_frames, depth_pixel_step),
        "source": ds.meta.get("source", {}),
        "created_by": ds.meta.get("created_by"),
    }


def dataset_warnings(summary: dict) -> list[str]:
    """Likely mistakes visible in a summary, one line each.

    Flags: median depth over 50 m or under 5 cm (unit off by 1000x); over 8 m (large for indoor
    data, e.g. TUM depth read with scale 1000 instead of 5000); under 30 % valid depth; poses
    that never move; gaps over 10x the median frame interval and over 1 s; stamps that go
    backwards or repeat; rotations that are not orthonormal.

    Args:
        summary: the output of :func:`summarize_dataset`.

    Returns:
        Warning lines (empty when nothing looks wrong).
    """
    w: list[str] = []
    dep, traj, tm = summary.get("depth", {}), summary.get("trajectory", {}), summary.get("time", {})
    med = dep.get("median_m")
    if med is not None:
        if med > DEPTH_MEDIAN_TOO_LARGE_M:
            w.append(f"median depth {med:.1f} m: depth units look wrong (off by 1000x?); re-ingest with the right --depth-scale")
        elif med < DEPTH_MEDIAN_TOO_SMALL_M:
            w.append(f"median depth {med * 1000:.1f} mm: depth units look wrong (metres read as millimetres?); "
                     f"re-ingest with the right --depth-scale")
        elif med > DEPTH_MEDIAN_INDOOR_MAX_M:
            w.append(f"median depth {med:.1f} m is large for indoor data: maybe wrong depth scale (TUM uses 5000); "
                     f"check --depth-scale")
    if dep.get("sampled_frames") and dep.get("valid_share", 1.0) < DEPTH_VALID_MIN_SHARE:
        hint = " (depth over 65.5 m is stored as invalid: wrong --depth-scale?)" if dep["valid_share"] < 0.01 else ""
        w.append(f"only {dep['valid_share']:.0%} of depth pixels are valid in the sampled frames{hint}")
    if summary.get("frames", 0) > 1 and traj.get("static"):
        w.append(f"all {summary['frames']} poses are identical: the camera never moves (no pose source? check the pose file or topic)")
    if traj.get("non_orthonormal"):
        n = traj["non_orthonormal"]
        w.append(f"{n} pose{' has a rotation' if n == 1 else 's have rotations'} that {'is' if n == 1 else 'are'} not orthonormal "
                 f"(max |R^T R - I| = {traj['max_orthonormal_error']:.2g}); check the pose file")
    if tm.get("backward_steps"):
        n = tm["backward_steps"]
        w.append(f"stamps go backwards {n} time{'s' if n != 1 else ''} (first at frame {tm.get('first_backward_frame')}); "
                 f"frames are not in time order")
    if tm.get("repeated_stamps"):
        n = tm["repeated_stamps"]
        w.append(f"{n} frame{'s repeat' if n != 1 else ' repeats'} the previous frame's stamp")
    gaps = tm.get("gaps") or []
    if gaps:
        g = gaps[0]
        w.append(f"{tm.get('gap_count', len(gaps))} time gaps over {GAP_FACTOR:g}x the median frame interval "
                 f"({tm['median_interval_s']:.3g} s); largest {g['gap_s']:.1f} s before frame {g['frame']} "
                 f"(dropped frames or joined recordings?)")
    return w


def _fmt_num(x: float | None, unit: str = "", fmt: str = ".2f") -> str:
    return "-" if x is None else f"{x:{fmt}}{unit}"


def format_dataset_summary(summary: dict, warnings: list[str] | None = None) -> Table:
    """A rich table of a summary for the CLI.

    Args:
        summary: the output of :func:`summarize_dataset`.
        warnings: warning lines to add as rows (e.g. :func:`dataset_warnings`); none by default,
            so a caller printing the warnings itself does not show them twice.

    Returns:
        A :class:`rich.table.Table`.
    """
    warnings = warnings or []
    t = Table(title=f"dataset {summary.get('root', '')}", show_header=False, title_justify="left")
    t.add_column("item", style="bold")
    t.add_column("value", overflow="fold")
    eps = summary.get("episodes", {})
    t.add_row("frames", str(summary.get("frames", 0)))
    t.add_row("episodes", f"{len(eps)}: " + ", ".join(f"{k} ({v})" for k, v in list(eps.items())[:8])
              + (" ..." if len(eps) > 8 else ""))
    for name, c in summary.get("cameras", {}).items():
        t.add_row("camera" if name == "camera" else f"camera {name}",
                  f"{c['width']}x{c['height']}  fx={c['fx']:.1f} fy={c['fy']:.1f} cx={c['cx']:.1f} cy={c['cy']:.1f}")
    tm = summary.get("time", {})
    rate = 1.0 / tm["median_interval_s"] if tm.get("median_interval_s") else None
    t.add_row("time span", f"{tm.get('duration_s', 0.0):.1f} s" + (f", {rate:.1f} frames/s (median)" if rate else ""))
    tr = summary.get("trajectory", {})
    ext = tr.get("extent_m", [0, 0, 0])
    t.add_row("trajectory", f"{tr.get('length_m', 0.0):.2f} m, {tr.get('rotation_deg', 0.0):.0f} deg turned, "
                            f"extent {ext[0]:.2f} x {ext[1]:.2f} x {ext[2]:.2f} m")
    d = summary.get("depth", {})
    if d.get("sampled_frames"):
        t.add_row("depth", f"{_fmt_num(d.get('min_m'))} / {_fmt_num(d.get('median_m'))} / {_fmt_num(d.get('max_m'))} m "
                           f"(min / median / max), {d.get('valid_share', 0.0):.0%} valid, {d['sampled_frames']} frames sampled")
    src = summary.get("source", {})
    for i, item in enumerate([src, *src.get("inputs", [])] if src else []):
        desc = ", ".join(f"{k}={v}" for k, v in item.items() if not isinstance(v, (dict, list)))
        if desc:
            t.add_row("source" if i == 0 else "input", Text(desc))
    for line in warnings:
        t.add_row(Text("warning", style="yellow"), Text(line, style="yellow"))
    return t
