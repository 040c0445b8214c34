"""Streaming colour/depth pairing by header stamp.

Each colour image is matched to the depth image with the nearest header stamp within a
tolerance. A colour image is decided as soon as a depth image with a stamp beyond
``colour + tolerance`` has arrived (per-topic stamps increase), so only a small window is
buffered. Unmatched images are dropped and counted, never shifted.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Iterator

from lookaround_cli.io.messages import ImageMsg


class StampPairer:
    """Pairs two image streams by header stamp.

    Args:
        tolerance_ns: maximum |colour - depth| stamp difference (ns).
        max_pending: bound on buffered colour images (if depth stops arriving, the oldest are
            decided early), which bounds memory.
    """

    def __init__(self, tolerance_ns: int, max_pending: int = 64) -> None:
        self.tol = int(tolerance_ns)
        self.max_pending = max_pending
        self.colour: deque[ImageMsg] = deque()
        self.depth: deque[ImageMsg] = deque()
        self.last_depth_stamp: int | None = None
        self.dropped: Counter[str] = Counter()
        self.offsets_ns: list[int] = []  # nearest colour-depth offsets of unmatched colour (clock diagnostics)

    def push_colour(self, msg: ImageMsg) -> Iterator[tuple[ImageMsg, ImageMsg]]:
        self.colour.append(msg)
        yield from self._drain(final=False)

    def push_depth(self, msg: ImageMsg) -> Iterator[tuple[ImageMsg, ImageMsg]]:
        if self.last_depth_stamp is not None and msg.stamp_ns < self.last_depth_stamp:
            # Out-of-order depth stamps: keep the buffer sorted.
            items = sorted([*self.depth, msg], key=lambda m: m.stamp_ns)
            self.depth = deque(items)
        else:
            self.depth.append(msg)
        self.last_depth_stamp = max(self.last_depth_stamp or msg.stamp_ns, msg.stamp_ns)
        yield from self._drain(final=False)

    def finish(self) -> Iterator[tuple[ImageMsg, ImageMsg]]:
        """Decide everything still buffered (end of the log)."""
        yield from self._drain(final=True)
        if self.depth:
            self.dropped["depth without colour"] += len(self.depth)
            self.depth.clear()

    def _drain(self, final: bool) -> Iterator[tuple[ImageMsg, ImageMsg]]:
        while self.colour:
            c = self.colour[0]
            decidable = final or len(self.colour) > self.max_pending or (
                self.last_depth_stamp is not None and self.last_depth_stamp > c.stamp_ns + self.tol)
            if not decidable:
                return
            self.colour.popleft()
            # Depth older than any colour still to come can never match: drop it.
            while self.depth and self.depth[0].stamp_ns < c.stamp_ns - self.tol:
                self.depth.popleft()
                self.dropped["depth without colour"] += 1
            best, best_dt = None, None
            for i, d in enumerate(self.depth):
                dt = abs(d.stamp_ns - c.stamp_ns)
                if best_dt is None or dt < best_dt:
                    best, best_dt = i, dt
                if d.stamp_ns > c.stamp_ns + self.tol:
                    break
            if best is not None and best_dt is not None and best_dt <= self.tol:
                d = self.depth[best]
                del self.depth[best]
                yield c, d
            else:
                self.dropped["colour without depth within tolerance"] += 1
                if best is not None and best_dt is not None and len(self.offsets_ns) < 1000:
                    self.offsets_ns.append(int(self.depth[best].stamp_ns - c.stamp_ns))
