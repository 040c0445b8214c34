"""Ingest statistics shared by folder and log ingest (printed as the summary, kept in dataset.json)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Self

import numpy as np

from lookaround_cli.io.dataset import DEPTH_SCALE_MM


@dataclass
class IngestStats:
    """What an ingest wrote and dropped; shared by folder and log ingest.

    Feed it with :meth:`add_frame` / :meth:`drop` while writing, then call :meth:`finish`.

    Attributes:
        written: frames written.
        dropped: frames dropped, by reason.
        first_stamp_ns, last_stamp_ns: stamps of the first and last written frame (ns).
        path_length_m: sum of camera-centre steps between consecutive written frames of the same
            episode (m).
        depth_min_m, depth_median_m, depth_max_m: valid depth over all written frames (m; the
            median at 1 mm resolution), sampled on every 4th pixel row and column.
        source: description of the input (files, formats, conventions).
    """

    written: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    first_stamp_ns: int | None = None
    last_stamp_ns: int | None = None
    path_length_m: float = 0.0
    depth_min_m: float | None = None
    depth_median_m: float | None = None
    depth_max_m: float | None = None
    source: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        # Accumulators are plain attributes, not fields, so dataclass-to-JSON helpers skip them.
        self._hist: np.ndarray | None = None
        self._last_pos: np.ndarray | None = None
        self._last_episode: str | None = None

    def drop(self, reason: str, n: int = 1) -> None:
        """Count ``n`` dropped frames for ``reason``."""
        if n:
            self.dropped[reason] = self.dropped.get(reason, 0) + int(n)

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())

    def add_frame(self, stamp_ns: int, T_world_cam: np.ndarray, depth_m: np.ndarray | None = None,
                  episode: str | None = None, depth_mm: np.ndarray | None = None) -> None:
        """Account for one written frame.

        Args:
            stamp_ns: its stamp (ns).
            T_world_cam: (4, 4) camera-to-world transform.
            depth_m: (H, W) depth in metres (0/NaN invalid), or None.
            episode: episode name; the path length does not bridge episodes.
            depth_mm: (H, W) uint16 depth in millimetres (0 invalid), instead of ``depth_m``: the
                same statistics as ``depth_m = depth_mm * float32(1e-3)`` without that copy.
        """
        self.written += 1
        if self.first_stamp_ns is None:
            self.first_stamp_ns = int(stamp_ns)
        self.last_stamp_ns = int(stamp_ns)
        pos = np.asarray(T_world_cam, dtype=np.float64)[:3, 3]
        if self._last_pos is not None and episode == self._last_episode:
            self.path_length_m += float(np.linalg.norm(pos - self._last_pos))
        self._last_pos, self._last_episode = pos.copy(), episode
        # Every 4th pixel in each direction: statistics at 1/16 of the cost, same answer to the mm
        # for any real depth image (this runs on the ingest's main thread for every frame).
        if depth_mm is not None:
            mm = np.asarray(depth_mm)[::4, ::4]
            mm = mm[mm > 0]
            if mm.size:
                # rint(float32(v) * float32(1e-3) * 1000) == v for every uint16 v, and the scaling is
                # monotone: the same histogram, minimum and maximum as the metres path
                self._add_depth(np.bincount(mm), float(np.float32(mm.min()) * np.float32(1e-3)),
                                float(np.float32(mm.max()) * np.float32(1e-3)))
        elif depth_m is not None:
            d = np.asarray(depth_m, dtype=np.float32)[::4, ::4]
            d = d[d > 0]  # NaN compares False
            if d.size:
                mm = np.minimum(np.rint(d * DEPTH_SCALE_MM), 65535).astype(np.int32)
                self._add_depth(np.bincount(mm.ravel()), float(d.min()), float(d.max()))

    def _add_depth(self, hist: np.ndarray, lo: float, hi: float) -> None:
        """Add one frame's millimetre histogram (any length up to 65536) and depth range (m)."""
        if self._hist is None:
            self._hist = np.zeros(65536, dtype=np.int64)
        self._hist[: hist.size] += hist
        self.depth_min_m = lo if self.depth_min_m is None else min(self.depth_min_m, lo)
        self.depth_max_m = hi if self.depth_max_m is None else max(self.depth_max_m, hi)

    def finish(self) -> Self:
        """Compute the depth median; returns self."""
        if self._hist is not None and self._hist.sum() > 0:
            c = np.cumsum(self._hist)
            self.depth_median_m = float(np.searchsorted(c, c[-1] / 2.0)) / DEPTH_SCALE_MM
        return self

    @property
    def duration_s(self) -> float | None:
        if self.first_stamp_ns is None or self.last_stamp_ns is None:
            return None
        return (self.last_stamp_ns - self.first_stamp_ns) * 1e-9

    def to_dict(self) -> dict:
        """JSON-serialisable view (without internal accumulators)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["dropped"], d["source"] = dict(self.dropped), dict(self.source)
        d["duration_s"] = self.duration_s
        return d

    def summary_lines(self) -> list[str]:
        """Human-readable lines for the CLI."""
        lines = [f"wrote {self.written} frames" + (f" over {self.duration_s:.1f} s" if self.duration_s else "")
                 + f", camera path {self.path_length_m:.2f} m"]
        if self.depth_median_m is not None:
            lines.append(f"depth {self.depth_min_m:.2f} / {self.depth_median_m:.2f} / {self.depth_max_m:.2f} m (min / median / max)")
        for reason, n in sorted(self.dropped.items(), key=lambda kv: -kv[1]):
            lines.append(f"dropped {n} frames: {reason}")
        return lines
