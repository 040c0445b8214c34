"""Part templates: furniture of the six task classes and distractors, built from primitives.

Each template returns a :class:`Template` in the object's local frame: origin at the centre of
the footprint on the floor, z up, the object's front facing local +y (its back at ``y = -d/2``).
Dimensions are sampled from realistic ranges and scaled by ``s`` (the style's size factor), so
instances of one class differ in shape and size. Material *roles* (``fabric``, ``wood``...) are
resolved to concrete materials per object by the generator; roles ending in a digit
(``book3``) are sampled independently.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lookaround_cli.sim.mesh import Part, box_from_bounds, cylinder, ellipsoid, rot_z

#: Placement kinds: ``wall`` (back against a wall), ``corner`` (near a wall or in a corner),
#: ``free`` (anywhere in the room), ``surface`` (on a support surface), ``wall_mount`` (hung on a
#: wall at ``mount_z``), ``rug`` (flat on the floor, in free space).
PLACEMENTS = ("wall", "corner", "free", "surface", "wall_mount", "rug")


@dataclass
class Surface:
    """A horizontal support surface in the local frame: ``rect = (x0, y0, x1, y1)`` at height ``z`` (m)."""

    rect: tuple[float, float, float, float]
    z: float


@dataclass
class Template:
    """A built object.

    Attributes:
        category: ``couch``, ``chair``...
        name: template name.
        parts: the pieces, local frame.
        size: footprint width (local x), depth (local y) and height (m).
        placement: one of :data:`PLACEMENTS`.
        surfaces: support surfaces for smaller objects.
        mount_z: bottom height for ``wall_mount`` objects (m).
    """

    category: str
    name: str
    parts: list[Part]
    size: tuple[float, float, float]
    placement: str
    surfaces: list[Surface] = field(default_factory=list)
    mount_z: float = 0.0


def _b(lo, hi, role: str) -> Part:
    v, t = box_from_bounds(lo, hi)
    return Part(v, t, role)


def _cyl(rb: float, rt: float, h: float, role: str, z0: float = 0.0, xy=(0.0, 0.0), seg: int = 14, sxy=(1.0, 1.0)) -> Part:
    v, t = cylinder(rb, rt, h, seg, z0, xy, sxy)
    return Part(v, t, role)


def _ell(r, c, role: str, stacks: int = 7, slices: int = 10) -> Part:
    v, t = ellipsoid(r, c, stacks, slices)
    return Part(v, t, role)


def _rx(p: Part, angle: float, pivot=(0.0, 0.0, 0.0)) -> Part:
    """Rotate a part about the x axis through ``pivot``."""
    c, s = math.cos(angle), math.sin(angle)
    R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    pv = np.asarray(pivot, float)
    return Part((p.vertices - pv) @ R.T + pv, p.triangles, p.role, p.material)


def _ry(p: Part, angle: float, pivot=(0.0, 0.0, 0.0)) -> Part:
    c, s = math.cos(angle), math.sin(angle)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    pv = np.asarray(pivot, float)
    return Part((p.vertices - pv) @ R.T + pv, p.triangles, p.role, p.material)


def _rz(p: Part, angle: float) -> Part:
    return Part(p.vertices @ rot_z(angle).T, p.triangles, p.role, p.material)


def _legs(x: float, y: float, h: float, t: float, role: str, round_: bool = False) -> list[Part]:
    """Four legs of height ``h`` and width ``t`` at (+-x, +-y)."""
    out = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            if round_:
                out.append(_cyl(t / 2, t / 2, h, role, 0.0, (sx * x, sy * y), seg=8))
            else:
                out.append(_b((sx * x - t / 2, sy * y - t / 2, 0), (sx * x + t / 2, sy * y + t / 2, h), role))
    return out


def _extent(parts: list[Part]) -> tuple[float, float, float]:
    v = np.concatenate([p.vertices for p in parts])
    return (float(2 * np.abs(v[:, 0]).max()), float(2 * np.abs(v[:, 1]).max()), float(v[:, 2].max()))


# ============================================================================ couch
def couch_sofa(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(1.7, 2.2) * s, rng.uniform(0.85, 0.95) * s
    seat, back_h = rng.uniform(0.4, 0.46), rng.uniform(0.78, 0.9) * s
    aw, ah, leg, bt = rng.uniform(0.14, 0.22), seat + rng.uniform(0.14, 0.22), rng.uniform(0.04, 0.1), rng.uniform(0.16, 0.22)
    ct = 0.12
    parts = [_b((-w / 2 + aw, -d / 2 + bt, leg), (w / 2 - aw, d / 2, seat - ct), "fabric"),
             _b((-w / 2, -d / 2, leg), (w / 2, -d / 2 + bt, back_h), "fabric")]
    for x0, x1 in ((-w / 2, -w / 2 + aw), (w / 2 - aw, w / 2)):
        parts.append(_b((x0, -d / 2, leg), (x1, d / 2, ah), "fabric"))
    n = int(rng.integers(2, 4))
    inner = w - 2 * aw
    for i in range(n):
        x0 = -w / 2 + aw + i * inner / n + 0.01
        x1 = x0 + inner / n - 0.02
        parts.append(_b((x0, -d / 2 + bt, seat - ct), (x1, d / 2 - 0.01, seat), "fabric2"))
        parts.append(_b((x0, -d / 2 + bt, seat), (x1, -d / 2 + bt + 0.16, back_h - 0.06), "fabric2"))
    parts += _legs(w / 2 - 0.06, d / 2 - 0.06, leg, 0.05, "wood_dark")
    return Template("couch", "sofa", parts, (w, d, back_h), "wall", [])


def couch_loveseat(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(1.3, 1.6) * s, rng.uniform(0.8, 0.9) * s
    seat, back_h, aw, leg = rng.uniform(0.4, 0.45), rng.uniform(0.75, 0.85) * s, rng.uniform(0.16, 0.22), rng.uniform(0.08, 0.14)
    ah = seat + 0.14
    parts = [_b((-w / 2 + aw, -d / 2 + 0.18, leg), (w / 2 - aw, d / 2, seat), "fabric"),
             _b((-w / 2, -d / 2, leg), (w / 2, -d / 2 + 0.18, back_h - 0.08), "fabric")]
    roll = _ry(_cyl(0.08, 0.08, w, "fabric", -w / 2, (0.0, 0.0), seg=10), math.pi / 2)  # along x
    parts.append(Part(roll.vertices + [0, -d / 2 + 0.09, back_h - 0.08], roll.triangles, "fabric"))
    for sx in (-1, 1):
        x0, x1 = (-w / 2, -w / 2 + aw) if sx < 0 else (w / 2 - aw, w / 2)
        parts.append(_b((x0, -d / 2, leg), (x1, d / 2, ah), "fabric"))
        arm = _cyl(aw / 2, aw / 2, d, "fabric", -d / 2, (0.0, 0.0), seg=10)
        arm = _rx(arm, -math.pi / 2)
        parts.append(Part(arm.vertices + [(x0 + x1) / 2, 0, ah], arm.triangles, "fabric"))
    parts += _legs(w / 2 - 0.07, d / 2 - 0.07, leg, 0.04, "wood_dark", round_=True)
    return Template("couch", "loveseat", parts, _extent(parts)[:2] + (back_h,), "wall")


def couch_sectional(rng: np.random.Generator, s: float) -> Template:
    w, d0 = rng.uniform(2.2, 2.8) * s, rng.uniform(0.88, 0.95) * s
    ext, cw = rng.uniform(0.55, 0.75) * s, rng.uniform(0.8, 0.95)
    seat, back_h, leg = rng.uniform(0.38, 0.44), rng.uniform(0.75, 0.85), 0.05
    d = d0 + ext
    y0 = -d / 2
    side = 1 if rng.random() < 0.5 else -1
    parts = [_b((-w / 2, y0, leg), (w / 2, y0 + 0.2, back_h), "fabric"),
             _b((-w / 2, y0 + 0.2, leg), (w / 2, y0 + d0, seat), "fabric")]
    cx0, cx1 = (w / 2 - cw, w / 2) if side > 0 else (-w / 2, -w / 2 + cw)
    parts.append(_b((cx0, y0 + d0, leg), (cx1, d / 2, seat), "fabric"))
    ax0, ax1 = (-w / 2, -w / 2 + 0.16) if side > 0 else (w / 2 - 0.16, w / 2)
    parts.append(_b((ax0, y0, leg), (ax1, y0 + d0, seat + 0.18), "fabric"))
    n = int(rng.integers(3, 5))
    for i in range(n):
        x0 = -w / 2 + i * w / n + 0.02
        parts.append(_b((x0, y0 + 0.2, seat), (x0 + w / n - 0.04, y0 + 0.36, back_h - 0.05), "fabric2"))
    parts += _legs(w / 2 - 0.05, d0 / 2 - 0.05, leg, 0.04, "wood_dark")
    for p in parts[-4:]:
        p.vertices[:, 1] += y0 + d0 / 2
    return Template("couch", "sectional", parts, (w, d, back_h), "wall")


def couch_modern(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(1.6, 2.1) * s, rng.uniform(0.8, 0.9) * s
    leg, seat_t, back_h = rng.uniform(0.14, 0.2), rng.uniform(0.18, 0.24), rng.uniform(0.7, 0.8)
    seat = leg + seat_t
    role = "leather" if rng.random() < 0.5 else "fabric"
    parts = [_b((-w / 2, -d / 2, leg), (w / 2, d / 2, seat), role),
             _b((-w / 2, -d / 2, seat), (w / 2, -d / 2 + 0.14, back_h), role)]
    for sx in (-1, 1):
        x0 = -w / 2 if sx < 0 else w / 2 - 0.07
        parts.append(_b((x0, -d / 2, seat), (x0 + 0.07, d / 2, seat + 0.16), role))
    n = int(rng.integers(2, 4))
    for i in range(n):
        x0 = -w / 2 + 0.08 + i * (w - 0.16) / n
        parts.append(_b((x0 + 0.01, -d / 2 + 0.14, seat), (x0 + (w - 0.16) / n - 0.01, -d / 2 + 0.3, back_h - 0.04), "fabric2"))
    parts += _legs(w / 2 - 0.1, d / 2 - 0.08, leg, 0.03, "metal", round_=True)
    return Template("couch", "modern", parts, (w, d, back_h), "wall")


# ============================================================================ potted plant
def _pot(rng: np.random.Generator, r: float, h: float) -> list[Part]:
    if rng.random() < 0.3:
        parts = [_b((-r, -r, 0), (r, r, h), "pot")]
    else:
        parts = [_cyl(r * rng.uniform(0.7, 0.85), r, h, "pot", seg=14)]
    parts.append(_cyl(r * 0.92, r * 0.92, 0.01, "soil", h - 0.02, seg=12))
    return parts


def plant_bush(rng: np.random.Generator, s: float) -> Template:
    r, h = rng.uniform(0.12, 0.18) * s, rng.uniform(0.25, 0.4) * s
    parts = _pot(rng, r, h)
    for _ in range(int(rng.integers(3, 7))):
        rr = rng.uniform(0.12, 0.22) * s
        a = rng.uniform(0, 2 * math.pi)
        off = rng.uniform(0, r * 0.9)
        parts.append(_ell((rr, rr * rng.uniform(0.8, 1.2), rr * rng.uniform(0.8, 1.3)),
                          (off * math.cos(a), off * math.sin(a), h + rr * 0.7 + rng.uniform(0, 0.2)), "foliage"))
    return Template("potted plant", "bush", parts, _extent(parts), "corner")


def plant_tall(rng: np.random.Generator, s: float) -> Template:
    r, h = rng.uniform(0.15, 0.22) * s, rng.uniform(0.32, 0.45) * s
    trunk = rng.uniform(0.7, 1.1) * s
    parts = _pot(rng, r, h)
    parts.append(_cyl(0.025, 0.018, trunk, "trunk", h - 0.02, seg=6))
    for _ in range(int(rng.integers(2, 5))):
        rr = rng.uniform(0.18, 0.32) * s
        a = rng.uniform(0, 2 * math.pi)
        off = rng.uniform(0.05, 0.2)
        parts.append(_ell((rr, rr * rng.uniform(0.8, 1.2), rr * rng.uniform(0.7, 1.1)),
                          (off * math.cos(a), off * math.sin(a), h + trunk + rng.uniform(-0.15, 0.15)), "foliage"))
    return Template("potted plant", "tall", parts, _extent(parts), "corner")


def plant_snake(rng: np.random.Generator, s: float) -> Template:
    r, h = rng.uniform(0.1, 0.16) * s, rng.uniform(0.22, 0.35) * s
    parts = _pot(rng, r, h)
    for _ in range(int(rng.integers(6, 12))):
        lh = rng.uniform(0.35, 0.9) * s
        leaf = _cyl(rng.uniform(0.03, 0.05), 0.0, lh, "foliage", 0.0, seg=4, sxy=(1.0, 0.25))
        leaf = _rx(leaf, rng.uniform(-0.3, 0.3))
        leaf = _rz(leaf, rng.uniform(0, 2 * math.pi))
        a, off = rng.uniform(0, 2 * math.pi), rng.uniform(0, r * 0.7)
        parts.append(Part(leaf.vertices + [off * math.cos(a), off * math.sin(a), h - 0.02], leaf.triangles, "foliage"))
    return Template("potted plant", "snake", parts, _extent(parts), "corner")


def plant_small(rng: np.random.Generator, s: float) -> Template:
    r, h = rng.uniform(0.06, 0.09) * s, rng.uniform(0.09, 0.14) * s
    parts = _pot(rng, r, h)
    for _ in range(int(rng.integers(1, 4))):
        rr = rng.uniform(0.07, 0.12) * s
        a, off = rng.uniform(0, 2 * math.pi), rng.uniform(0, r * 0.6)
        parts.append(_ell((rr, rr, rr * rng.uniform(0.8, 1.4)), (off * math.cos(a), off * math.sin(a), h + rr * 0.8), "foliage"))
    return Template("potted plant", "small", parts, _extent(parts), "surface")


# ============================================================================ bed
def _bedding(w: float, d: float, z: float, rng: np.random.Generator, pillows: int) -> list[Part]:
    mt = rng.uniform(0.18, 0.24)
    parts = [_b((-w / 2, -d / 2, z), (w / 2, d / 2, z + mt), "pillow")]
    y_b = -d / 2 + rng.uniform(0.45, 0.7)
    parts.append(_b((-w / 2 - 0.03, y_b, z + mt - 0.05), (w / 2 + 0.03, d / 2 + 0.03, z + mt + 0.05), "bedding"))
    pw = (w - 0.1) / pillows
    for i in range(pillows):
        x0 = -w / 2 + 0.05 + i * pw
        parts.append(_b((x0 + 0.02, -d / 2 + 0.05, z + mt), (x0 + pw - 0.02, -d / 2 + 0.4, z + mt + 0.12), "pillow2"))
    return parts


def bed_double(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(1.4, 1.8) * s, rng.uniform(2.0, 2.15)
    fz, hb = rng.uniform(0.3, 0.38), rng.uniform(0.9, 1.2)
    parts = [_b((-w / 2, -d / 2 + 0.06, 0.1), (w / 2, d / 2, fz), "wood")]
    parts += _legs(w / 2 - 0.05, d / 2 - 0.05, 0.1, 0.06, "wood")
    parts.append(_b((-w / 2 - 0.02, -d / 2, 0), (w / 2 + 0.02, -d / 2 + 0.06, hb), "wood"))
    bedding = _bedding(w - 0.06, d - 0.12, fz, rng, 2)
    for p in bedding:
        p.vertices[:, 1] += 0.03
    parts += bedding
    return Template("bed", "double", parts, (w + 0.06, d + 0.06, hb), "wall", [])


def bed_single(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(0.9, 1.05) * s, rng.uniform(1.95, 2.05)
    fz = rng.uniform(0.28, 0.35)
    parts = [_b((-w / 2, -d / 2 + 0.05, 0.12), (w / 2, d / 2 - 0.05, fz), "wood")]
    parts += _legs(w / 2 - 0.04, d / 2 - 0.1, 0.12, 0.05, "wood")
    parts.append(_b((-w / 2, -d / 2, 0), (w / 2, -d / 2 + 0.05, rng.uniform(0.8, 1.0)), "wood"))
    parts.append(_b((-w / 2, d / 2 - 0.05, 0), (w / 2, d / 2, rng.uniform(0.5, 0.7)), "wood"))
    parts += _bedding(w - 0.04, d - 0.12, fz, rng, 1)
    return Template("bed", "single", parts, _extent(parts), "wall")


def bed_platform(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(1.5, 1.9) * s, rng.uniform(2.05, 2.2)
    fz = rng.uniform(0.2, 0.26)
    hw = w + rng.uniform(0.2, 0.5)
    parts = [_b((-w / 2 - 0.08, -d / 2 + 0.08, 0), (w / 2 + 0.08, d / 2 + 0.08, fz), "wood_dark"),
             _b((-hw / 2, -d / 2, 0), (hw / 2, -d / 2 + 0.08, rng.uniform(0.85, 1.05)), "fabric")]
    for z in (0.55, 0.8):
        parts.append(_b((-hw / 2, -d / 2 + 0.08, z), (hw / 2, -d / 2 + 0.1, z + 0.04), "wood_dark"))
    bedding = _bedding(w, d - 0.1, fz, rng, int(rng.integers(2, 4)))
    for p in bedding:
        p.vertices[:, 1] += 0.09
    parts += bedding
    return Template("bed", "platform", parts, _extent(parts), "wall")


# ============================================================================ toilet
def _bowl(z0: float, h: float, y: float, scale: float, role: str = "ceramic") -> list[Part]:
    return [_cyl(0.15, 0.19, h, role, z0, (0.0, y), seg=16, sxy=(1.0, scale)),
            _cyl(0.19, 0.19, 0.025, "seat", z0 + h, (0.0, y), seg=16, sxy=(1.0, scale))]


def toilet_floor(rng: np.random.Generator, s: float) -> Template:
    d = rng.uniform(0.65, 0.75)
    tw, td = rng.uniform(0.36, 0.44), rng.uniform(0.16, 0.2)
    y0 = -d / 2
    by = y0 + td + 0.19 * 1.25
    parts = [_b((-tw / 2, y0, 0.38), (tw / 2, y0 + td, rng.uniform(0.72, 0.8)), "ceramic"),
             _cyl(0.1, 0.12, 0.3, "ceramic", 0.0, (0.0, by - 0.03), seg=14, sxy=(1.0, 1.3))]
    parts += _bowl(0.28, 0.12, by, 1.25)
    if rng.random() < 0.5:  # lid up
        parts.append(_b((-0.17, y0 + td + 0.005, 0.42), (0.17, y0 + td + 0.025, 0.8), "seat"))
    else:
        parts.append(_cyl(0.185, 0.185, 0.02, "seat", 0.425, (0.0, by), seg=16, sxy=(1.0, 1.25)))
    return Template("toilet", "floor", parts, _extent(parts), "wall")


def toilet_compact(rng: np.random.Generator, s: float) -> Template:
    d = rng.uniform(0.58, 0.65)
    y0 = -d / 2
    by = y0 + 0.15 + 0.19
    parts = [_b((-0.19, y0, 0.38), (0.19, y0 + 0.15, rng.uniform(0.62, 0.7)), "ceramic"),
             _cyl(0.12, 0.13, 0.3, "ceramic", 0.0, (0.0, by - 0.02), seg=14)]
    parts += _bowl(0.28, 0.12, by, 1.0)
    parts.append(_cyl(0.185, 0.185, 0.02, "seat", 0.425, (0.0, by), seg=16))
    return Template("toilet", "compact", parts, _extent(parts), "wall")


def toilet_wallhung(rng: np.random.Generator, s: float) -> Template:
    d = rng.uniform(0.55, 0.62)
    y0 = -d / 2
    by = y0 + 0.12 + 0.2 * 1.2
    parts = [_b((-0.25, y0, 0.0), (0.25, y0 + 0.12, rng.uniform(1.0, 1.2)), "panel"),
             _b((-0.1, y0 + 0.12, 0.95), (0.1, y0 + 0.13, 1.1), "metal")]
    parts += _bowl(0.28, 0.14, by, 1.2)
    parts.append(_b((-0.12, y0 + 0.12, 0.3), (0.12, by, 0.42), "ceramic"))
    parts.append(_cyl(0.185, 0.185, 0.02, "seat", 0.445, (0.0, by), seg=16, sxy=(1.0, 1.2)))
    return Template("toilet", "wallhung", parts, _extent(parts), "wall")


# ============================================================================ tv
def _screen(w: float, h: float, t: float, z0: float, bezel: float) -> list[Part]:
    body = _b((-w / 2, -t / 2, z0), (w / 2, t / 2, z0 + h), "tv_body")
    scr = _b((-w / 2 + bezel, t / 2, z0 + bezel), (w / 2 - bezel, t / 2 + 0.004, z0 + h - bezel), "screen")
    return [body, scr]


def tv_stand(rng: np.random.Generator, s: float) -> Template:
    w = rng.uniform(0.8, 1.3) * s
    h, t, sh = w * rng.uniform(0.56, 0.6), rng.uniform(0.03, 0.06), rng.uniform(0.08, 0.14)
    parts = _screen(w, h, t, sh, rng.uniform(0.01, 0.03))
    parts += [_b((-0.03, -0.02 - t / 2, 0.02), (0.03, t / 2 - 0.005, sh + 0.05), "tv_body"),
              _b((-w * 0.15, -0.11, 0), (w * 0.15, 0.1, 0.02), "tv_body")]
    return Template("tv", "stand", parts, _extent(parts), "surface")


def tv_legs(rng: np.random.Generator, s: float) -> Template:
    w = rng.uniform(0.9, 1.4) * s
    h, t, sh = w * rng.uniform(0.56, 0.6), rng.uniform(0.03, 0.05), rng.uniform(0.06, 0.1)
    parts = _screen(w, h, t, sh, rng.uniform(0.008, 0.02))
    for sx in (-1, 1):
        parts.append(_b((sx * w * 0.4 - 0.015, -0.12, 0), (sx * w * 0.4 + 0.015, 0.12, 0.015), "tv_body"))
        parts.append(_b((sx * w * 0.4 - 0.015, -0.01, 0.015), (sx * w * 0.4 + 0.015, 0.01, sh + 0.02), "tv_body"))
    return Template("tv", "legs", parts, _extent(parts), "surface")


def tv_wall(rng: np.random.Generator, s: float) -> Template:
    w = rng.uniform(0.9, 1.5) * s
    h, t = w * rng.uniform(0.56, 0.6), rng.uniform(0.03, 0.05)
    parts = _screen(w, h, t, 0.0, rng.uniform(0.008, 0.02))
    for p in parts:
        p.vertices[:, 1] += t / 2
    return Template("tv", "wall", parts, (w, t + 0.01, h), "wall_mount", [], mount_z=float(rng.uniform(0.9, 1.3)))


def tv_crt(rng: np.random.Generator, s: float) -> Template:
    w = rng.uniform(0.45, 0.65) * s
    h, dep = w * rng.uniform(0.8, 0.9), w * rng.uniform(0.75, 0.9)
    parts = [_b((-w / 2, -dep / 2 + 0.15, 0), (w / 2, dep / 2, h), "tv_body"),
             _b((-w / 2 + 0.08, -dep / 2, 0.06), (w / 2 - 0.08, -dep / 2 + 0.15, h - 0.06), "tv_body"),
             _b((-w / 2 + 0.05, dep / 2, 0.06), (w / 2 - 0.05, dep / 2 + 0.005, h - 0.1), "screen")]
    return Template("tv", "crt", parts, _extent(parts), "surface")


# ============================================================================ dining table
def table_rect4(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(1.2, 1.8) * s, rng.uniform(0.8, 1.0) * s
    h, th = rng.uniform(0.72, 0.78), rng.uniform(0.03, 0.05)
    parts = [_b((-w / 2, -d / 2, h - th), (w / 2, d / 2, h), "wood")]
    lt = rng.uniform(0.05, 0.07)
    parts += _legs(w / 2 - 0.06, d / 2 - 0.06, h - th, lt, "wood", round_=rng.random() < 0.4)
    if rng.random() < 0.6:
        parts.append(_b((-w / 2 + 0.05, -d / 2 + 0.05, h - th - 0.08), (w / 2 - 0.05, d / 2 - 0.05, h - th), "wood"))
    return Template("dining table", "rect4", parts, (w, d, h), "free", [Surface((-w / 2 + 0.05, -d / 2 + 0.05, w / 2 - 0.05, d / 2 - 0.05), h)])


def table_round(rng: np.random.Generator, s: float) -> Template:
    r, h = rng.uniform(0.45, 0.65) * s, rng.uniform(0.72, 0.77)
    parts = [_cyl(r, r, 0.04, "wood", h - 0.04, seg=28)]
    if rng.random() < 0.5:
        parts += [_cyl(0.06, 0.05, h - 0.04, "wood", 0.0, seg=10), _cyl(r * 0.5, r * 0.45, 0.04, "wood", 0.0, seg=20)]
    else:
        for k in range(4):
            a = k * math.pi / 2 + math.pi / 4
            parts.append(_cyl(0.025, 0.025, h - 0.04, "wood", 0.0, ((r - 0.12) * math.cos(a), (r - 0.12) * math.sin(a)), seg=8))
    q = r * 0.65
    return Template("dining table", "round", parts, (2 * r, 2 * r, h), "free", [Surface((-q, -q, q, q), h)])


def table_trestle(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(1.5, 2.0) * s, rng.uniform(0.8, 0.95) * s
    h = rng.uniform(0.73, 0.78)
    parts = [_b((-w / 2, -d / 2, h - 0.05), (w / 2, d / 2, h), "wood")]
    for sx in (-1, 1):
        x = sx * (w / 2 - 0.25)
        parts += [_b((x - 0.04, -d / 2 + 0.1, 0.06), (x + 0.04, d / 2 - 0.1, h - 0.05), "wood"),
                  _b((x - 0.06, -d / 2 + 0.06, 0), (x + 0.06, d / 2 - 0.06, 0.06), "wood")]
    parts.append(_b((-w / 2 + 0.25, -0.03, 0.25), (w / 2 - 0.25, 0.03, 0.33), "wood"))
    return Template("dining table", "trestle", parts, (w, d, h), "free", [Surface((-w / 2 + 0.05, -d / 2 + 0.05, w / 2 - 0.05, d / 2 - 0.05), h)])


# ============================================================================ distractors
def chair(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(0.42, 0.5), rng.uniform(0.42, 0.5)
    sz, bh = rng.uniform(0.43, 0.47), rng.uniform(0.82, 0.95)
    role = "wood" if rng.random() < 0.6 else "metal"
    parts = [_b((-w / 2, -d / 2, sz - 0.04), (w / 2, d / 2, sz), "seat_fabric" if rng.random() < 0.5 else role)]
    parts += _legs(w / 2 - 0.03, d / 2 - 0.03, sz - 0.04, 0.035, role, round_=role == "metal")
    if rng.random() < 0.5:
        parts.append(_b((-w / 2, -d / 2, sz), (w / 2, -d / 2 + 0.03, bh), role))
    else:
        for sx in (-1, 1):
            parts.append(_b((sx * (w / 2 - 0.03) - 0.0175, -d / 2 + 0.0125, sz), (sx * (w / 2 - 0.03) + 0.0175, -d / 2 + 0.0475, bh), role))
        for z in (bh - 0.1, sz + 0.2):
            parts.append(_b((-w / 2 + 0.03, -d / 2 + 0.015, z), (w / 2 - 0.03, -d / 2 + 0.045, z + 0.07), role))
    return Template("chair", "chair", parts, (w, d, bh), "free")


def stool(rng: np.random.Generator, s: float) -> Template:
    r, h = rng.uniform(0.15, 0.2), rng.uniform(0.45, 0.65)
    parts = [_cyl(r, r, 0.04, "wood", h - 0.04, seg=14)]
    for k in range(3):
        a = k * 2 * math.pi / 3
        parts.append(_cyl(0.015, 0.015, h - 0.04, "metal", 0.0, (0.7 * r * math.cos(a), 0.7 * r * math.sin(a)), seg=6))
    return Template("stool", "stool", parts, (2 * r, 2 * r, h), "free")


def armchair(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(0.75, 0.9), rng.uniform(0.75, 0.85)
    seat, bh, leg = rng.uniform(0.4, 0.45), rng.uniform(0.8, 0.95), rng.uniform(0.06, 0.15)
    parts = [_b((-w / 2 + 0.14, -d / 2 + 0.16, leg), (w / 2 - 0.14, d / 2, seat), "fabric"),
             _b((-w / 2, -d / 2, leg), (w / 2, -d / 2 + 0.16, bh), "fabric")]
    for sx in (-1, 1):
        x0 = -w / 2 if sx < 0 else w / 2 - 0.14
        parts.append(_b((x0, -d / 2, leg), (x0 + 0.14, d / 2, seat + 0.2), "fabric"))
    parts += _legs(w / 2 - 0.05, d / 2 - 0.05, leg, 0.04, "wood_dark")
    return Template("armchair", "armchair", parts, (w, d, bh), "corner")


def cabinet(rng: np.random.Generator, s: float, low: bool = False, kind: str = "cabinet") -> Template:
    w = rng.uniform(1.2, 1.8) if low else rng.uniform(0.6, 1.2)
    d = rng.uniform(0.38, 0.45)
    h = rng.uniform(0.4, 0.55) if low else rng.uniform(0.6, 0.9)
    parts = [_b((-w / 2, -d / 2, 0.05), (w / 2, d / 2, h), "wood"), _b((-w / 2 + 0.03, -d / 2 + 0.03, 0), (w / 2 - 0.03, d / 2 - 0.03, 0.05), "wood_dark")]
    n = int(rng.integers(2, 4))
    for i in range(n):
        x = -w / 2 + (i + 0.5) * w / n
        parts.append(_b((x - 0.06, d / 2, h - 0.1), (x + 0.06, d / 2 + 0.02, h - 0.08), "metal"))
        parts.append(_b((-w / 2 + i * w / n + 0.004, d / 2, 0.06), (-w / 2 + (i + 1) * w / n - 0.004, d / 2 + 0.005, h - 0.01), "wood2"))
    return Template(kind, kind, parts, (w, d + 0.02, h), "wall", [Surface((-w / 2 + 0.03, -d / 2 + 0.03, w / 2 - 0.03, d / 2 - 0.03), h)])


def nightstand(rng: np.random.Generator, s: float) -> Template:
    w, d, h = rng.uniform(0.4, 0.5), rng.uniform(0.35, 0.42), rng.uniform(0.45, 0.6)
    parts = [_b((-w / 2, -d / 2, 0), (w / 2, d / 2, h), "wood"),
             _b((-w / 2 + 0.03, d / 2, h * 0.55), (w / 2 - 0.03, d / 2 + 0.01, h - 0.04), "wood2"),
             _b((-0.04, d / 2 + 0.01, h * 0.75), (0.04, d / 2 + 0.025, h * 0.75 + 0.02), "metal")]
    return Template("nightstand", "nightstand", parts, (w, d + 0.03, h), "wall", [Surface((-w / 2 + 0.03, -d / 2 + 0.03, w / 2 - 0.03, d / 2 - 0.03), h)])


def shelf(rng: np.random.Generator, s: float) -> Template:
    w, d, h = rng.uniform(0.6, 1.2), rng.uniform(0.28, 0.35), rng.uniform(1.2, 2.0)
    t = 0.025
    parts = [_b((-w / 2, -d / 2, 0), (-w / 2 + t, d / 2, h), "wood"), _b((w / 2 - t, -d / 2, 0), (w / 2, d / 2, h), "wood"),
             _b((-w / 2, -d / 2, 0), (w / 2, -d / 2 + 0.01, h), "wood")]
    n = int(rng.integers(3, 6))
    zs = np.linspace(0.05, h - t, n + 1)
    for z in zs:
        parts.append(_b((-w / 2 + t, -d / 2 + 0.01, z), (w / 2 - t, d / 2, z + t), "wood"))
    for z0, z1 in zip(zs[:-1], zs[1:]):
        x = -w / 2 + t + 0.01
        while x < w / 2 - t - 0.05 and rng.random() < 0.93:
            bw = rng.uniform(0.02, 0.05)
            bh = min(rng.uniform(0.15, 0.3), z1 - z0 - t - 0.01)
            if rng.random() < 0.15:
                x += rng.uniform(0.05, 0.15)
                continue
            parts.append(_b((x, -d / 2 + 0.02, z0 + t), (x + bw, d / 2 - rng.uniform(0.0, 0.06), z0 + t + bh), f"book{int(rng.integers(6))}"))
            x += bw + 0.003
    return Template("shelf", "bookshelf", parts, (w, d, h), "wall")


def wardrobe(rng: np.random.Generator, s: float) -> Template:
    w, d, h = rng.uniform(1.0, 1.6), rng.uniform(0.55, 0.62), rng.uniform(1.9, 2.15)
    parts = [_b((-w / 2, -d / 2, 0), (w / 2, d / 2, h), "wood"), _b((-0.005, d / 2, 0.05), (0.005, d / 2 + 0.003, h - 0.05), "wood_dark")]
    for sx in (-1, 1):
        parts.append(_b((sx * 0.05 - 0.01, d / 2, h * 0.45), (sx * 0.05 + 0.01, d / 2 + 0.025, h * 0.6), "metal"))
    return Template("wardrobe", "wardrobe", parts, (w, d + 0.03, h), "wall")


def floor_lamp(rng: np.random.Generator, s: float) -> Template:
    h = rng.uniform(1.4, 1.7)
    rb = rng.uniform(0.12, 0.16)
    parts = [_cyl(rb, rb, 0.03, "metal", 0.0, seg=14), _cyl(0.012, 0.012, h - 0.2, "metal", 0.03, seg=6),
             _cyl(rng.uniform(0.18, 0.24), rng.uniform(0.12, 0.16), 0.25, "shade", h - 0.25, seg=16)]
    return Template("lamp", "floor lamp", parts, _extent(parts), "corner")


def boxes(rng: np.random.Generator, s: float) -> Template:
    parts = []
    z = 0.0
    w0 = rng.uniform(0.35, 0.6)
    for i in range(int(rng.integers(1, 4))):
        w, d, h = w0 * rng.uniform(0.7, 1.0), w0 * rng.uniform(0.6, 0.9), rng.uniform(0.2, 0.4)
        dx, dy = rng.uniform(-0.03, 0.03, 2)
        parts.append(_b((-w / 2 + dx, -d / 2 + dy, z), (w / 2 + dx, d / 2 + dy, z + h), f"cardboard{i}"))
        z += h
        w0 *= 0.85
    return Template("box", "boxes", parts, _extent(parts), "corner")


def sink(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(0.55, 0.8), rng.uniform(0.42, 0.5)
    parts = [_b((-w / 2, -d / 2, 0.0), (w / 2, d / 2, 0.78), "wood"),
             _b((-w / 2 - 0.01, -d / 2, 0.78), (w / 2 + 0.01, d / 2 + 0.01, 0.85), "ceramic"),
             _b((-w / 2 + 0.08, -d / 2 + 0.1, 0.84), (w / 2 - 0.08, d / 2 - 0.06, 0.851), "ceramic2"),
             _cyl(0.015, 0.015, 0.18, "metal", 0.85, (0.0, -d / 2 + 0.05), seg=6)]
    return Template("sink", "sink", parts, (w + 0.02, d + 0.01, 0.85), "wall")


def bathtub(rng: np.random.Generator, s: float) -> Template:
    w, d, h = rng.uniform(1.5, 1.7), rng.uniform(0.7, 0.8), rng.uniform(0.5, 0.58)
    parts = [_b((-w / 2, -d / 2, 0), (w / 2, d / 2, h), "ceramic"), _b((-w / 2 + 0.08, -d / 2 + 0.08, h), (w / 2 - 0.08, d / 2 - 0.08, h + 0.002), "ceramic2")]
    return Template("bathtub", "bathtub", parts, (w, d, h), "wall")


def counter(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(1.6, 2.6), 0.6
    parts = [_b((-w / 2, -d / 2, 0.08), (w / 2, d / 2 - 0.02, 0.87), "wood"), _b((-w / 2, -d / 2, 0), (w / 2, d / 2 - 0.07, 0.08), "wood_dark"),
             _b((-w / 2 - 0.01, -d / 2, 0.87), (w / 2 + 0.01, d / 2 + 0.01, 0.91), "stone")]
    n = max(2, int(w / 0.5))
    for i in range(n):
        x0 = -w / 2 + i * w / n
        parts.append(_b((x0 + 0.003, d / 2 - 0.02, 0.1), (x0 + w / n - 0.003, d / 2 - 0.015, 0.85), "wood2"))
    return Template("counter", "counter", parts, (w + 0.02, d + 0.01, 0.91), "wall", [Surface((-w / 2 + 0.05, -d / 2 + 0.05, w / 2 - 0.05, d / 2 - 0.05), 0.91)])


def fridge(rng: np.random.Generator, s: float) -> Template:
    w, d, h = rng.uniform(0.6, 0.75), rng.uniform(0.62, 0.7), rng.uniform(1.7, 1.95)
    parts = [_b((-w / 2, -d / 2, 0), (w / 2, d / 2, h), "appliance"),
             _b((-w / 2 + 0.01, d / 2, h * 0.62), (w / 2 - 0.01, d / 2 + 0.005, h * 0.625), "metal"),
             _b((w / 2 - 0.08, d / 2, h * 0.68), (w / 2 - 0.06, d / 2 + 0.03, h * 0.85), "metal")]
    return Template("fridge", "fridge", parts, (w, d + 0.03, h), "wall")


def rug(rng: np.random.Generator, s: float) -> Template:
    w, d = rng.uniform(1.2, 2.4), rng.uniform(0.8, 1.7)
    if rng.random() < 0.3:
        parts = [_cyl(w / 2, w / 2, 0.01, "rug", 0.0, seg=24, sxy=(1.0, d / w))]
    else:
        parts = [_b((-w / 2, -d / 2, 0), (w / 2, d / 2, 0.01), "rug")]
    return Template("rug", "rug", parts, (w, d, 0.01), "rug")


# Clutter on surfaces.
def clutter(rng: np.random.Generator, s: float) -> Template:
    k = int(rng.integers(6))
    if k == 0:  # book stack
        parts, z = [], 0.0
        for i in range(int(rng.integers(1, 4))):
            w, d, h = rng.uniform(0.15, 0.25), rng.uniform(0.12, 0.18), rng.uniform(0.02, 0.05)
            p = _rz(_b((-w / 2, -d / 2, z), (w / 2, d / 2, z + h), f"book{i}"), rng.uniform(-0.3, 0.3))
            parts.append(p)
            z += h
        name = "books"
    elif k == 1:
        r = rng.uniform(0.035, 0.05)
        parts, name = [_cyl(r * 0.85, r, rng.uniform(0.08, 0.12), "misc", seg=10)], "cup"
    elif k == 2:
        parts, name = [_cyl(rng.uniform(0.05, 0.07), rng.uniform(0.1, 0.14), rng.uniform(0.05, 0.08), "misc", seg=14)], "bowl"
    elif k == 3:
        r = rng.uniform(0.05, 0.08)
        h = rng.uniform(0.15, 0.3)
        parts, name = [_cyl(r * 0.7, r, h * 0.7, "misc", seg=12), _cyl(r, r * 0.4, h * 0.3, "misc", h * 0.7, seg=12)], "vase"
    elif k == 4:
        w, d, h = rng.uniform(0.1, 0.3), rng.uniform(0.1, 0.25), rng.uniform(0.05, 0.2)
        parts, name = [_b((-w / 2, -d / 2, 0), (w / 2, d / 2, h), "misc")], "box"
    else:
        parts, name = [], "fruit"
        for _ in range(int(rng.integers(1, 4))):
            r = rng.uniform(0.035, 0.05)
            parts.append(_ell((r, r, r * 0.9), (rng.uniform(-0.06, 0.06), rng.uniform(-0.06, 0.06), r * 0.9), "misc2"))
    return Template("clutter", name, parts, _extent(parts), "surface")


def floor_clutter(rng: np.random.Generator, s: float) -> Template:
    k = int(rng.integers(3))
    if k == 0:
        r = rng.uniform(0.15, 0.22)
        parts, name = [_cyl(r * 0.85, r, rng.uniform(0.25, 0.4), "basket", seg=14)], "basket"
    elif k == 1:
        r = rng.uniform(0.08, 0.13)
        parts, name = [_ell((r, r, r), (0, 0, r), "misc", 8, 12)], "ball"
    else:
        parts, name = [_b((-0.06, -0.14, 0), (0.06, 0.14, 0.09), "misc"), _b((0.08, -0.14, 0), (0.2, 0.14, 0.09), "misc")], "shoes"
        for p in parts:
            p.vertices[:, 0] -= 0.07
    return Template("clutter", name, parts, _extent(parts), "corner")


TemplateFn = Callable[[np.random.Generator, float], Template]

#: Task-class templates by category, then name.
TASK_TEMPLATES: dict[str, dict[str, TemplateFn]] = {
    "couch": {"sofa": couch_sofa, "loveseat": couch_loveseat, "sectional": couch_sectional, "modern": couch_modern},
    "potted plant": {"bush": plant_bush, "tall": plant_tall, "snake": plant_snake, "small": plant_small},
    "bed": {"double": bed_double, "single": bed_single, "platform": bed_platform},
    "toilet": {"floor": toilet_floor, "compact": toilet_compact, "wallhung": toilet_wallhung},
    "tv": {"stand": tv_stand, "legs": tv_legs, "wall": tv_wall, "crt": tv_crt},
    "dining table": {"rect4": table_rect4, "round": table_round, "trestle": table_trestle},
}

#: Distractor templates by category.
DISTRACTOR_TEMPLATES: dict[str, TemplateFn] = {
    "chair": chair, "stool": stool, "armchair": armchair, "cabinet": cabinet, "nightstand": nightstand,
    "tv cabinet": lambda rng, s: cabinet(rng, s, low=True, kind="tv cabinet"), "shelf": shelf, "wardrobe": wardrobe,
    "lamp": floor_lamp, "box": boxes, "sink": sink, "bathtub": bathtub, "counter": counter, "fridge": fridge,
    "rug": rug, "clutter": clutter, "floor clutter": floor_clutter,
}
