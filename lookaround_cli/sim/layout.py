"""Apartment floor plans: rooms from a binary space partition, doors that connect them, walls.

The apartment covers ``[0, width] x [0, depth]`` (m). Every partition line becomes an interior wall
of thickness ``wall_t`` centred on the line with one door that joins a room on each side, so the
rooms always form one connected apartment (a spanning tree of doors). Outer walls of thickness
``outer_t`` lie outside the rectangle.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

Rect = tuple[float, float, float, float]  # xmin, ymin, xmax, ymax


@dataclass
class Door:
    """An opening in the wall line ``x = c`` (``axis="x"``) or ``y = c`` (``axis="y"``) over ``[lo, hi]``."""

    axis: str
    c: float
    lo: float
    hi: float
    rooms: tuple[int, int]

    def center(self) -> tuple[float, float]:
        m = (self.lo + self.hi) / 2
        return (self.c, m) if self.axis == "x" else (m, self.c)


@dataclass
class Split:
    """A cut of the floor plan into two rooms: the wall line ``x = c`` (``axis="x"``) or ``y = c``
    (``axis="y"``) over ``[lo, hi]`` (m)."""

    axis: str
    c: float
    lo: float
    hi: float


@dataclass
class Layout:
    """A floor plan.

    Attributes:
        width, depth: apartment size (m).
        height: ceiling height (m).
        rooms: room rectangles up to the wall centre lines.
        kinds: room kind per room (``living``, ``kitchen``, ``bedroom``, ``bathroom``, ``study``).
        doors: the doors.
        walls: wall boxes as ``(xmin, ymin, xmax, ymax)`` footprints, floor to ceiling.
        lintels: boxes above the doors (footprint, from ``door_height`` to the ceiling).
        wall_t, outer_t: wall thicknesses (m).
        door_height: top of the door openings (m).
    """

    width: float
    depth: float
    height: float
    rooms: list[Rect]
    kinds: list[str]
    doors: list[Door]
    walls: list[Rect] = field(default_factory=list)
    lintels: list[Rect] = field(default_factory=list)
    wall_t: float = 0.1
    outer_t: float = 0.15
    door_height: float = 2.05

    def interior(self, i: int) -> Rect:
        """Room ``i`` without the walls (m)."""
        x0, y0, x1, y1 = self.rooms[i]
        h = self.wall_t / 2
        eps = 1e-6
        return (x0 + (h if x0 > eps else 0.0), y0 + (h if y0 > eps else 0.0),
                x1 - (h if x1 < self.width - eps else 0.0), y1 - (h if y1 < self.depth - eps else 0.0))

    def room_at(self, x: float, y: float) -> int:
        """Index of the room containing (x, y), or -1."""
        for i, (x0, y0, x1, y1) in enumerate(self.rooms):
            if x0 <= x < x1 and y0 <= y < y1:
                return i
        return -1

    def exterior_sides(self, i: int) -> list[str]:
        """Sides of room ``i`` on the outer wall: subset of ``S``, ``N``, ``W``, ``E``."""
        x0, y0, x1, y1 = self.rooms[i]
        eps = 1e-6
        out = []
        if y0 < eps:
            out.append("S")
        if y1 > self.depth - eps:
            out.append("N")
        if x0 < eps:
            out.append("W")
        if x1 > self.width - eps:
            out.append("E")
        return out


def _snap(v: float, q: float = 0.05) -> float:
    return round(v / q) * q


def generate_layout(rng: np.random.Generator, width: float, depth: float, n_rooms: int, height: float,
                    min_room: float = 2.5, door_width: tuple[float, float] = (0.85, 1.0)) -> Layout:
    """Partition an apartment into rooms and connect them with doors.

    Args:
        rng: random generator.
        width, depth: apartment size (m).
        n_rooms: wanted number of rooms (fewer when the apartment is too small).
        height: ceiling height (m).
        min_room: smallest room side (m).
        door_width: door width range (m).

    Returns:
        The layout, with walls and lintels.
    """
    rects: list[Rect] = [(0.0, 0.0, _snap(width), _snap(depth))]
    splits: list[Split] = []
    while len(rects) < n_rooms:
        order = sorted(range(len(rects)), key=lambda i: -(rects[i][2] - rects[i][0]) * (rects[i][3] - rects[i][1]))
        done = False
        for i in order:
            x0, y0, x1, y1 = rects[i]
            w, h = x1 - x0, y1 - y0
            axes = []
            if w >= 2 * min_room:
                axes.append("x")
            if h >= 2 * min_room:
                axes.append("y")
            if not axes:
                continue
            if len(axes) == 2:
                axis = "x" if (w >= h) == (rng.random() < 0.8) else "y"
            else:
                axis = axes[0]
            if axis == "x":
                c = _snap(rng.uniform(x0 + min_room, x1 - min_room))
                rects[i:i + 1] = [(x0, y0, c, y1), (c, y0, x1, y1)]
                splits.append(Split("x", c, y0, y1))
            else:
                c = _snap(rng.uniform(y0 + min_room, y1 - min_room))
                rects[i:i + 1] = [(x0, y0, x1, c), (x0, c, x1, y1)]
                splits.append(Split("y", c, x0, x1))
            done = True
            break
        if not done:
            break
    doors: list[Door] = []
    for sp in splits:
        pairs = []
        for a, ra in enumerate(rects):
            for b, rb in enumerate(rects):
                if sp.axis == "x" and abs(ra[2] - sp.c) < 1e-6 and abs(rb[0] - sp.c) < 1e-6:
                    lo, hi = max(ra[1], rb[1], sp.lo), min(ra[3], rb[3], sp.hi)
                elif sp.axis == "y" and abs(ra[3] - sp.c) < 1e-6 and abs(rb[1] - sp.c) < 1e-6:
                    lo, hi = max(ra[0], rb[0], sp.lo), min(ra[2], rb[2], sp.hi)
                else:
                    continue
                if hi - lo >= door_width[1] + 0.4:
                    pairs.append((a, b, lo, hi))
        if not pairs:  # cannot happen with min_room >= 2 * door width, kept for safety
            continue
        a, b, lo, hi = pairs[int(rng.integers(len(pairs)))]
        dw = float(rng.uniform(*door_width))
        start = _snap(rng.uniform(lo + 0.2, hi - 0.2 - dw), 0.01)
        doors.append(Door(sp.axis, sp.c, start, start + dw, (a, b)))
    kinds = _assign_kinds(rects, rng)
    lay = Layout(_snap(width), _snap(depth), float(height), rects, kinds, doors)
    _build_walls(lay, splits)
    return lay


def _assign_kinds(rects: list[Rect], rng: np.random.Generator) -> list[str]:
    area = [(r[2] - r[0]) * (r[3] - r[1]) for r in rects]
    order = list(np.argsort(area)[::-1])
    kinds = [""] * len(rects)
    if len(rects) == 1:
        return ["living"]
    kinds[order[0]] = "living"
    kinds[order[-1]] = "bathroom"
    rest = order[1:-1]
    seq = ["kitchen", "bedroom", "bedroom", "study", "bedroom"]
    if len(rest) == 1:
        seq = ["bedroom"]
    for k, i in enumerate(rest):
        kinds[i] = seq[k % len(seq)]
    return kinds


def _build_walls(lay: Layout, splits: list[Split]) -> None:
    t, T, W, D = lay.wall_t, lay.outer_t, lay.width, lay.depth
    lay.walls = [(-T, -T, W + T, 0.0), (-T, D, W + T, D + T), (-T, 0.0, 0.0, D), (W, 0.0, W + T, D)]
    for sp in splits:
        cuts = sorted((d.lo, d.hi) for d in lay.doors if d.axis == sp.axis and abs(d.c - sp.c) < 1e-6 and sp.lo - 1e-6 <= d.lo and d.hi <= sp.hi + 1e-6)
        pos = sp.lo
        for lo, hi in cuts + [(sp.hi, sp.hi)]:
            if lo - pos > 1e-3:
                lay.walls.append((sp.c - t / 2, pos, sp.c + t / 2, lo) if sp.axis == "x" else (pos, sp.c - t / 2, lo, sp.c + t / 2))
            pos = max(pos, hi)
    for d in lay.doors:
        lay.lintels.append((d.c - t / 2, d.lo, d.c + t / 2, d.hi) if d.axis == "x" else (d.lo, d.c - t / 2, d.hi, d.c + t / 2))
