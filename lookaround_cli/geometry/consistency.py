"""Do a dataset's poses, intrinsics and depth agree with each other?

For a few frame pairs ``(i, j = i + gap)``, frame i's depth is back-projected, moved into frame j's
camera with the two poses and projected into j; the figure is the share of those points (among
the ones that land inside j on a valid depth pixel) whose depth agrees with j's depth within a
tolerance. Correct data scores high (rendered data > 0.8, real sensors lower); a wrong pose
convention scores near zero. The same figure for inverted and for OpenGL-converted poses tells
which convention would fit better.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from lookaround_cli.geometry import se3
from lookaround_cli.geometry.camera import Intrinsics, backproject, project, transform_points

if TYPE_CHECKING:  # geometry must not import io at run time
    from lookaround_cli.io.dataset import Dataset

GOOD = 0.8
BAD = 0.3
MIN_FIT = 0.1  # below this share nothing fits: no convention is preferred
MIN_OVERLAP_POINTS = 200
# Each alternative maps a stored T_world_cam to what it would be under another reading of the file.
ALTERNATIVES: dict[str, str] = {
    "inverted": "the file holds world-to-camera poses (ingest with the poses inverted)",
    "gl": "the poses use OpenGL camera axes (ingest with pose convention gl)",
    "inverted+gl": "world-to-camera poses in OpenGL camera axes (invert and use pose convention gl)",
}


def _alternative(T: np.ndarray, name: str) -> np.ndarray:
    if name == "original":
        return T
    if name == "inverted":
        return se3.invert(T)
    if name == "gl":
        return T @ se3.T_GL_CV
    if name == "inverted+gl":
        return se3.invert(T) @ se3.T_GL_CV
    raise ValueError(f"unknown pose alternative {name!r}")


@dataclass
class PoseCheck:
    """Result of :func:`check_pose_consistency`.

    Attributes:
        pairs: frame index pairs (i, j) checked.
        fractions: per pair, share of overlapping points whose depth agrees within ``tol_m``
            (NaN when under ``MIN_OVERLAP_POINTS`` points overlap).
        overlaps: per pair, share of frame i's sampled points that land on valid depth in j.
        median: median of the finite fractions (0 when none).
        tol_m: agreement tolerance (m).
        gap: frame gap used.
        alternatives: median figure for other readings of the poses (``inverted``, ``gl``,
            ``inverted+gl``); empty when the figure is good.
        status: ``good``, ``fair``, ``bad`` or ``unknown`` (no pair to check).
        verdict: one line for the user.
    """

    pairs: list[tuple[int, int]]
    fractions: list[float]
    overlaps: list[float]
    median: float
    tol_m: float
    gap: int
    alternatives: dict[str, float] = field(default_factory=dict)
    status: str = "unknown"
    verdict: str = ""

    def summary(self) -> str:
        """One line for the CLI: the verdict, plus the alternatives' figures when they were computed."""
        if not self.alternatives:
            return self.verdict
        alts = ", ".join(f"{k} {v:.0%}" for k, v in self.alternatives.items())
        return f"{self.verdict} [as given {self.median:.0%}; {alts}]"

    def to_dict(self) -> dict:
        """JSON-serialisable view (NaN as None)."""
        clean = [None if not np.isfinite(f) else float(f) for f in self.fractions]
        return {"pairs": [list(p) for p in self.pairs], "fractions": clean, "overlaps": [float(o) for o in self.overlaps],
                "median": float(self.median), "tol_m": self.tol_m, "gap": self.gap,
                "alternatives": dict(self.alternatives), "status": self.status, "verdict": self.verdict}


def _choose_pairs(episodes: list[str], n_pairs: int, gap: int) -> tuple[list[tuple[int, int]], int]:
    """Evenly spread pairs (i, i + gap) inside one episode run; the gap shrinks for short datasets."""
    n = len(episodes)
    if n < 2:
        return [], gap
    # Run id: increments wherever the episode changes between consecutive frames.
    run = np.concatenate([[0], np.cumsum([a != b for a, b in zip(episodes[:-1], episodes[1:])])])
    longest = int(np.max(np.bincount(run)))
    if longest < 2:
        return [], gap
    # Short datasets: shrink the gap so that up to n_pairs pairs still fit.
    gap = max(1, min(gap, longest - min(n_pairs, longest - 1)))
    i = np.arange(n - gap)
    cand = i[run[i] == run[i + gap]]
    pick = np.unique(np.rint(np.linspace(0, len(cand) - 1, min(n_pairs, len(cand)))).astype(int))
    return [(int(cand[k]), int(cand[k] + gap)) for k in pick], gap


def pair_agreement(depth_i: np.ndarray, depth_j: np.ndarray, intr_i: Intrinsics, intr_j: Intrinsics,
                   T_j_i: np.ndarray, tol_m: float, sample: np.ndarray | None = None) -> tuple[float, float, int]:
    """Depth agreement of frame i seen from frame j.

    Args:
        depth_i, depth_j: (H, W) float32 depth in metres, 0 = invalid.
        intr_i, intr_j: their intrinsics.
        T_j_i: (4, 4) transform from camera i to camera j (``inv(T_world_j) @ T_world_i``).
        tol_m: agreement tolerance (m).
        sample: optional indices into frame i's valid points to use (a subsample).

    Points that land behind frame j's surface (further than ``d_j + tol``) are hidden from j by
    something in front of them and cannot be compared; they are left out. Points in front of the
    surface (free space j saw through) count as disagreement.

    Returns:
        (share of compared points that agree, share of points that overlap, number compared).
    """
    pts, _ = backproject(depth_i, intr_i)
    if sample is not None:
        pts = pts[sample[sample < len(pts)]]
    if len(pts) == 0:
        return float("nan"), 0.0, 0
    p_j = transform_points(T_j_i, pts)
    u, v, ok = project(p_j, intr_j)
    d_j = depth_j[v, u]
    ok &= np.isfinite(d_j) & (d_j > 0)
    overlap = int(ok.sum()) / len(pts)
    ok &= p_j[:, 2] <= d_j + tol_m  # occluded in j: not comparable
    n_ok = int(ok.sum())
    if n_ok < MIN_OVERLAP_POINTS:
        return float("nan"), overlap, n_ok
    agree = np.abs(p_j[ok, 2] - d_j[ok]) <= tol_m
    return float(agree.mean()), overlap, n_ok


def _median(values: list[float]) -> float:
    a = np.asarray(values, dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(np.median(a)) if a.size else 0.0


def check_pose_consistency(dataset: "Dataset", n_pairs: int = 8, gap: int = 10, tol_m: float = 0.02,
                           max_points: int = 20000, seed: int = 0) -> PoseCheck:
    """Check that poses, intrinsics and depth of a dataset agree (the ``--check-poses`` figure).

    Args:
        dataset: a :class:`~lookaround_cli.io.dataset.Dataset`.
        n_pairs: number of frame pairs to check.
        gap: frames between the two frames of a pair (shrunk for short datasets so that up to
            ``n_pairs`` pairs fit).
        tol_m: depth agreement tolerance (m).
        max_points: points sampled from each first frame.
        seed: random seed of the point subsample.

    Returns:
        The per-pair figures, their median, the figure under alternative pose readings when the
        median is not good, and a verdict.
    """
    pairs, gap = _choose_pairs([r.episode for r in dataset.records], n_pairs, gap)
    check = PoseCheck(pairs, [], [], 0.0, tol_m, gap)
    if not pairs:
        check.verdict = "not enough frames to check the poses (need two frames of one episode)"
        return check
    rng = np.random.default_rng(seed)
    poses = dataset.poses()
    loaded = []
    for i, j in pairs:
        d_i, d_j = dataset.load_depth(i), dataset.load_depth(j)
        n_valid = int(np.count_nonzero(d_i > 0))
        sample = rng.choice(n_valid, size=max_points, replace=False) if n_valid > max_points else None
        loaded.append((i, j, d_i, d_j, sample))

    def figures(name: str) -> tuple[list[float], list[float]]:
        fr, ov = [], []
        for i, j, d_i, d_j, sample in loaded:
            T_i, T_j = _alternative(poses[i], name), _alternative(poses[j], name)
            f, o, _ = pair_agreement(d_i, d_j, dataset.intrinsics(i), dataset.intrinsics(j),
                                     se3.invert(T_j) @ T_i, tol_m, sample)
            fr.append(f)
            ov.append(o)
        return fr, ov

    check.fractions, check.overlaps = figures("original")
    check.median = _median(check.fractions)
    if check.median < GOOD:
        check.alternatives = {name: _median(figures(name)[0]) for name in ALTERNATIVES}
    check.status, check.verdict = _verdict(check)
    return check


def _verdict(c: PoseCheck) -> tuple[str, str]:
    fig = f"{c.median:.0%} of points agree within {c.tol_m * 100:g} cm (frames {c.gap} apart, {len(c.pairs)} pairs)"
    if c.median >= GOOD:
        return "good", f"good: {fig}"
    if not np.any(np.isfinite(c.fractions)) and not any(v > 0 for v in c.alternatives.values()):
        return "bad", (f"poses or intrinsics look wrong: frame pairs {c.gap} apart do not overlap at all; check the pose "
                       f"convention (camera-to-world vs world-to-camera, OpenGL vs OpenCV axes) and the depth scale")
    name, best = max(c.alternatives.items(), key=lambda kv: kv[1], default=("", 0.0))
    # Clearly better: at least 10 points higher, and either twice the figure or half the misfit.
    if best >= MIN_FIT and best > c.median + 0.1 and (best > 2.0 * c.median or 1.0 - best < 0.5 * (1.0 - c.median)):
        return "bad", f"poses look wrong: {fig}, but {best:.0%} if {ALTERNATIVES[name]}"
    if c.median >= BAD:
        return "fair", f"fair: {fig}; sensor noise, little overlap or small pose errors (other pose conventions fit worse)"
    if c.median >= MIN_FIT and c.median > 3.0 * best:
        # Real sensors with large motion between frames land here; the convention is still clearly right.
        return "fair", (f"low but plausible for a real sensor: {fig}; the pose convention fits "
                        f"(others at most {best:.0%}); try {'a smaller gap or ' if c.gap > 1 else ''}a larger tolerance")
    return "bad", (f"poses or intrinsics look wrong: {fig}; check the pose convention (camera-to-world vs "
                   f"world-to-camera, OpenGL vs OpenCV axes) and the depth scale (no other pose convention fits better)")
