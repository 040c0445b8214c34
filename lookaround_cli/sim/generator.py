"""Procedural apartments: a floor plan, structure (walls, doors, floors, ceiling, windows, lamps) and
furniture of the six task classes plus distractors and clutter, placed with common sense.

Placement rules: everything stands on the floor or on a support surface (or hangs on a wall), wall
furniture has its back to a wall, nothing interpenetrates (footprints are checked on a 5 cm
raster, items on a surface against each other), nothing blocks a door, and after every piece of
furniture the free floor must still connect every door for an agent of the configured radius.
The same seed and style always give the same scene.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.errors import InputError
from lookaround_cli.sim.layout import Layout, generate_layout
from lookaround_cli.sim.materials import Material
from lookaround_cli.sim.mesh import MeshBuilder, box_from_bounds, cylinder, place, quad
from lookaround_cli.sim.navigation import compute_nav_grid
from lookaround_cli.sim.scene import Instance, PointLight, Room, Scene
from lookaround_cli.sim.styles import Style, get_style
from lookaround_cli.sim.templates import DISTRACTOR_TEMPLATES, TASK_TEMPLATES, Template

GENERATOR_VERSION = 1

_ROLE_ALIASES = {
    "fabric2": "fabric", "pillow2": "pillow", "wood2": "wood", "ceramic2": "ceramic", "seat_fabric": "fabric",
    "seat": "ceramic", "tv_body": "metal", "panel": "ceramic", "stone": "floor_tile", "appliance": "ceramic",
    "basket": "wood", "misc2": "misc", "cardboard": "cardboard",
}
_CARDBOARD = ((0.62, 0.47, 0.3), (0.7, 0.55, 0.36), (0.55, 0.42, 0.28))


@dataclass
class GeneratorConfig:
    """Apartment generator options.

    Attributes:
        rooms: number of rooms (None: the style's range).
        agent_radius_m: free paths must fit an agent of this radius (m).
        agent_height_m: body height used for the navigable floor (m).
        nav_cell_m: cell size of the navigable-floor grid (m).
        placement_cell_m: raster cell for footprint checks (m).
        attempts: whole-scene retries (with derived seeds) until every task class is present.
        require_all_classes: insist that each of the six classes appears at least once.
    """

    rooms: int | None = None
    agent_radius_m: float = 0.18
    agent_height_m: float = 1.25
    nav_cell_m: float = 0.025
    placement_cell_m: float = 0.05
    attempts: int = 12
    require_all_classes: bool = True


class _Builder:
    """Scene assembly state for one attempt."""

    #: every object must have free, connected floor within this distance of its footprint (m)
    REACH_M = 0.6

    def __init__(self, style: Style, rng: np.random.Generator, lay: Layout, cfg: GeneratorConfig) -> None:
        self.style, self.rng, self.lay, self.cfg = style, rng, lay, cfg
        self.mesh = MeshBuilder()
        self.materials: list[Material] = []
        self.instances: dict[int, Instance] = {}
        self.next_id = 1
        # Placement raster over the apartment.
        c = cfg.placement_cell_m
        self.cell = c
        self.x0, self.y0 = -lay.outer_t, -lay.outer_t
        self.gw = int(math.ceil((lay.width + 2 * lay.outer_t) / c))
        self.gh = int(math.ceil((lay.depth + 2 * lay.outer_t) / c))
        iy, ix = np.mgrid[0:self.gh, 0:self.gw]
        self.cx = self.x0 + (ix + 0.5) * c
        self.cy = self.y0 + (iy + 0.5) * c
        self.room_of = np.full((self.gh, self.gw), -1, np.int32)
        for i in range(len(lay.rooms)):
            x0, y0, x1, y1 = lay.interior(i)
            self.room_of[(self.cx >= x0) & (self.cx < x1) & (self.cy >= y0) & (self.cy < y1)] = i
        self.inside = self.room_of >= 0
        self.reserved = np.zeros_like(self.inside)
        for d in lay.doors:
            w = lay.wall_t / 2
            if d.axis == "x":
                self.inside |= (np.abs(self.cx - d.c) <= w + c) & (self.cy >= d.lo) & (self.cy <= d.hi)
                self.reserved |= (np.abs(self.cx - d.c) <= 0.85) & (self.cy >= d.lo - 0.15) & (self.cy <= d.hi + 0.15)
            else:
                self.inside |= (np.abs(self.cy - d.c) <= w + c) & (self.cx >= d.lo) & (self.cx <= d.hi)
                self.reserved |= (np.abs(self.cy - d.c) <= 0.85) & (self.cx >= d.lo - 0.15) & (self.cx <= d.hi + 0.15)
        self.occupied = np.zeros_like(self.inside)
        self.wall_items: list[tuple[int, str, float, float, float, float]] = []  # room, side, a0, a1, z0, z1
        self.supports: list[dict] = []
        self.reach_targets: list[tuple[float, float, float]] = []  # (x, y, radius) of placed objects
        self.probes = []
        for d in lay.doors:
            cxd, cyd = d.center()
            off = 0.5
            self.probes += [(cxd - off, cyd) if d.axis == "x" else (cxd, cyd - off), (cxd + off, cyd) if d.axis == "x" else (cxd, cyd + off)]

    # ------------------------------------------------------------------ materials and instances
    def material(self, role: str, cache: dict[str, int] | None = None) -> int:
        if cache is not None and role in cache:
            return cache[role]
        base = role.rstrip("0123456789")
        alias = _ROLE_ALIASES.get(base, base)
        rng = self.rng
        if cache is not None and base != role and base in cache and rng.random() < 0.3:
            idx = cache[base]
        elif cache is not None and alias != base and alias in cache and rng.random() < 0.5:
            idx = cache[alias]
        elif alias == "cardboard":
            rgb = np.asarray(_CARDBOARD[int(rng.integers(len(_CARDBOARD)))]) * rng.uniform(0.9, 1.1)
            rgb01 = np.clip(rgb, 0, 1)
            self.materials.append(Material((float(rgb01[0]), float(rgb01[1]), float(rgb01[2])), "plain", 0.3, 0.15, seed=int(rng.integers(1 << 20))))
            idx = len(self.materials) - 1
        else:
            m = self.style.material(alias, rng)
            if base == "ceramic2":
                m = dataclasses.replace(m, rgb=(float(m.rgb[0]) * 0.75, float(m.rgb[1]) * 0.75, float(m.rgb[2]) * 0.75))
            self.materials.append(m)
            idx = len(self.materials) - 1
        if cache is not None:
            cache[role] = idx
        return idx

    def new_instance(self, category: str, room: int | None, template: str | None = None, yaw: float | None = None) -> int:
        i = self.next_id
        self.next_id += 1
        cls = DEFAULT_TASK_CLASSES.index(category) + 1 if category in DEFAULT_TASK_CLASSES else 0
        self.instances[i] = Instance(i, category, cls, None if room is None else f"room{room}", template,
                                     None if yaw is None else float(math.remainder(yaw, 2 * math.pi)))
        return i

    def add_object(self, tpl: Template, x: float, y: float, yaw: float, z: float, room: int) -> int:
        inst = self.new_instance(tpl.category, room, tpl.name, yaw)
        cache: dict[str, int] = {}
        view = self.style.view
        back = view.back_roles.get(tpl.category) if view is not None else None
        side = view.side_roles.get(tpl.category) if view is not None else None
        for p in tpl.parts:
            mat = p.material if p.material is not None else self.material(p.role, cache)
            verts = place(p.vertices, yaw, (x, y, z))
            if (back or side) and p.material is None and p.role not in ("screen", "foliage", "soil"):
                self._add_sided(p, verts, inst, mat, back, side, cache)
            else:
                self.mesh.add(verts, p.triangles, inst, mat)
        for s in tpl.surfaces:
            self.supports.append({"room": room, "x": x, "y": y, "yaw": yaw, "z": z + s.z, "rect": s.rect, "items": [], "owner": inst})
        return inst

    def _add_sided(self, p, verts: np.ndarray, inst: int, mat: int, back: str | None, side: str | None,
                   cache: dict[str, int]) -> None:
        """Add a part whose back (local -y) and side (local +-x) faces take their own materials.

        Real furniture looks unlike itself from behind (a TV's ventilated plastic back, a couch's
        plain back panel): the faces are split by their local normal, so the difference is in the
        object, the same from every viewpoint that sees that face.
        """
        lv = np.asarray(p.vertices, np.float64)
        t = np.asarray(p.triangles, np.int64)
        n = np.cross(lv[t[:, 1]] - lv[t[:, 0]], lv[t[:, 2]] - lv[t[:, 0]])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        group = np.zeros(len(t), np.int8)  # 0 front/top, 1 back, 2 side
        if back:
            group[n[:, 1] < -0.7] = 1
        if side:
            group[(np.abs(n[:, 0]) > 0.7) & (group == 0)] = 2
        for g, role in ((0, None), (1, back), (2, side)):
            sel = group == g
            if sel.any():
                self.mesh.add(verts, t[sel], inst, mat if role is None else self.material(role, cache))

    # ------------------------------------------------------------------ footprint raster
    def footprint(self, x: float, y: float, yaw: float, w: float, d: float, margin: float = 0.0) -> np.ndarray:
        """(gh, gw) bool cells whose centre is inside the rotated rectangle (+ margin)."""
        c, s = math.cos(yaw), math.sin(yaw)
        r = math.hypot(w, d) / 2 + margin + self.cell
        j0 = max(int((x - r - self.x0) / self.cell), 0)
        j1 = min(int((x + r - self.x0) / self.cell) + 1, self.gw)
        i0 = max(int((y - r - self.y0) / self.cell), 0)
        i1 = min(int((y + r - self.y0) / self.cell) + 1, self.gh)
        out = np.zeros((self.gh, self.gw), bool)
        if j1 <= j0 or i1 <= i0:
            return out
        dx = self.cx[i0:i1, j0:j1] - x
        dy = self.cy[i0:i1, j0:j1] - y
        lx = c * dx + s * dy
        ly = -s * dx + c * dy
        out[i0:i1, j0:j1] = (np.abs(lx) <= w / 2 + margin) & (np.abs(ly) <= d / 2 + margin)
        return out

    def fits(self, fp: np.ndarray, room: int) -> bool:
        if not fp.any():
            return False
        return bool(np.all(self.room_of[fp] == room) and not (self.occupied[fp] | self.reserved[fp]).any())

    def connected(self, extra: np.ndarray, target: tuple[float, float, float] | None = None) -> bool:
        """Would the free floor still connect every door, keep part of every room, and leave every
        object (and ``target`` = (x, y, radius)) reachable, after occupying ``extra``?"""
        blocked = ~self.inside | self.occupied | extra
        clear = ndimage.distance_transform_edt(~blocked) * self.cell >= self.cfg.agent_radius_m + 0.06
        lab, n = ndimage.label(clear)
        if n == 0:
            return False
        labels = set()
        for px, py in self.probes:
            j, i = int((px - self.x0) / self.cell), int((py - self.y0) / self.cell)
            if not (0 <= i < self.gh and 0 <= j < self.gw) or lab[i, j] == 0:
                return False
            labels.add(int(lab[i, j]))
        if len(labels) > 1:
            return False
        if not labels:
            sizes = np.bincount(lab.ravel())
            sizes[0] = 0
            labels = {int(np.argmax(sizes))}
        main = lab == labels.pop()
        for i in range(len(self.lay.rooms)):
            room = self.room_of == i
            if main[room].sum() < 0.2 * room.sum():
                return False
        targets = self.reach_targets + ([target] if target is not None else [])
        if targets:
            to_main = ndimage.distance_transform_edt(~main) * self.cell
            for tx, ty, tr in targets:
                j = min(max(int((tx - self.x0) / self.cell), 0), self.gw - 1)
                i = min(max(int((ty - self.y0) / self.cell), 0), self.gh - 1)
                if to_main[i, j] > tr + self.REACH_M:
                    return False
        return True

    # ------------------------------------------------------------------ placement
    def _sides(self, room: int) -> list[tuple[str, tuple[float, float], tuple[float, float], float, float]]:
        """(name, start point, inward normal, length, yaw) of the 4 sides of the room interior."""
        x0, y0, x1, y1 = self.lay.interior(room)
        return [("S", (x0, y0), (0.0, 1.0), x1 - x0, 0.0), ("N", (x1, y1), (0.0, -1.0), x1 - x0, math.pi),
                ("W", (x0, y1), (1.0, 0.0), y1 - y0, -math.pi / 2), ("E", (x1, y0), (-1.0, 0.0), y1 - y0, math.pi / 2)]

    @staticmethod
    def _along(side: str) -> tuple[float, float]:
        return {"S": (1.0, 0.0), "N": (-1.0, 0.0), "W": (0.0, -1.0), "E": (0.0, 1.0)}[side]

    def _wall_span_free(self, room: int, side: str, a0: float, a1: float, z0: float, z1: float) -> bool:
        return not any(r == room and s == side and a0 < b1 and b0 < a1 and z0 < c1 and c0 < z1 for r, s, b0, b1, c0, c1 in self.wall_items)

    def place(self, tpl: Template, room: int, tries: int = 60, corner: bool = False, near: tuple[float, float] | None = None,
              free_margin: float = 0.0, group: list[tuple[Template, float, float, float]] | None = None) -> int | None:
        """Place ``tpl`` in ``room`` by its placement kind; returns the instance id or None."""
        rng = self.rng
        w, d, h = tpl.size
        x0, y0, x1, y1 = self.lay.interior(room)
        for _ in range(tries):
            if tpl.placement in ("wall", "wall_mount") or (tpl.placement == "corner" and rng.random() < 0.85):
                name, (sx, sy), (nx, ny), length, yaw = self._sides(room)[int(rng.integers(4))]
                ax, ay = self._along(name)
                span = w if tpl.placement != "corner" else max(w, d)
                if length < span + 0.1:
                    continue
                if corner or tpl.placement == "corner":
                    a = span / 2 + 0.03 if rng.random() < 0.5 else length - span / 2 - 0.03
                    a += rng.uniform(-0.02, 0.3) * (1 if a < length / 2 else -1)
                elif near is not None:
                    t = (near[0] - sx) * ax + (near[1] - sy) * ay
                    a = t + rng.choice([-1, 1]) * (rng.uniform(0.1, 0.2) + w / 2)
                else:
                    a = rng.uniform(span / 2 + 0.03, length - span / 2 - 0.03)
                a = float(np.clip(a, span / 2 + 0.02, length - span / 2 - 0.02))
                depth = d if tpl.placement != "corner" else max(w, d)
                gap = 0.005 if tpl.placement == "wall_mount" else 0.02
                x = sx + ax * a + nx * (depth / 2 + gap)
                y = sy + ay * a + ny * (depth / 2 + gap)
                if tpl.placement == "corner":
                    yaw = yaw + rng.choice([0.0, math.pi / 2, -math.pi / 2]) + rng.uniform(-0.3, 0.3)
                z0 = tpl.mount_z if tpl.placement == "wall_mount" else 0.0
                if not self._wall_span_free(room, name, a - span / 2, a + span / 2, z0, z0 + h):
                    continue
            else:
                m = free_margin
                if x1 - x0 < w + 2 * m or y1 - y0 < d + 2 * m:
                    m = 0.0
                if x1 - x0 < w or y1 - y0 < d:
                    return None
                x = rng.uniform(x0 + w / 2 + m, x1 - w / 2 - m)
                y = rng.uniform(y0 + d / 2 + m, y1 - d / 2 - m)
                yaw = rng.integers(4) * math.pi / 2 + rng.uniform(-0.15, 0.15)
                name, a, span, z0 = "", 0.0, 0.0, 0.0
            if tpl.placement == "wall_mount":
                # Nothing may stand below a wall-mounted object either (it could be taller).
                fp = self.footprint(x, y, yaw, w, d)
                if not self.fits(fp, room):
                    continue
            else:
                fp = self.footprint(x, y, yaw, w, d, 0.02)
                if group:
                    for gt, gx, gy, gyaw in group:
                        c, s = math.cos(yaw), math.sin(yaw)
                        fp |= self.footprint(x + c * gx - s * gy, y + s * gx + c * gy, yaw + gyaw, gt.size[0], gt.size[1], 0.02)
                if not self.fits(fp, room):
                    continue
                reach_r = math.hypot(w, d) / 2 + (max(gt.size[1] for gt, *_ in group) if group else 0.0)
                if tpl.placement != "rug" and not self.connected(fp, (x, y, reach_r)):
                    continue
            if tpl.placement != "rug":
                self.occupied |= fp
            if tpl.placement not in ("rug", "wall_mount"):
                self.reach_targets.append((x, y, reach_r))
            if name:
                self.wall_items.append((room, name, a - span / 2, a + span / 2, z0, z0 + h))
            inst = self.add_object(tpl, x, y, yaw, z0, room)
            if group:
                c, s = math.cos(yaw), math.sin(yaw)
                for gt, gx, gy, gyaw in group:
                    self.add_object(gt, x + c * gx - s * gy, y + s * gx + c * gy, yaw + gyaw, 0.0, room)
            return inst
        return None

    def place_on(self, tpl: Template, support: dict, centred: bool = False, tries: int = 15) -> int | None:
        """Put a small object on a support surface (no overlap with what is already there)."""
        rng = self.rng
        rx0, ry0, rx1, ry1 = support["rect"]
        w, d, _ = tpl.size
        rad = math.hypot(w, d) / 2
        for _ in range(tries):
            if centred:
                lx, ly, lyaw = (rx0 + rx1) / 2, (ry0 + ry1) / 2, 0.0
                if rx1 - rx0 < w or ry1 - ry0 < d:
                    return None
            else:
                if rx1 - rx0 < 2 * rad or ry1 - ry0 < 2 * rad:
                    if rx1 - rx0 < w or ry1 - ry0 < d:
                        return None
                    lx, ly, lyaw = rng.uniform(rx0 + w / 2, rx1 - w / 2), rng.uniform(ry0 + d / 2, ry1 - d / 2), 0.0
                else:
                    lx, ly, lyaw = rng.uniform(rx0 + rad, rx1 - rad), rng.uniform(ry0 + rad, ry1 - rad), rng.uniform(-math.pi, math.pi)
            if any(math.hypot(lx - ix, ly - iy) < rad + ir + 0.01 for ix, iy, ir in support["items"]):
                if centred:
                    return None
                continue
            support["items"].append((lx, ly, rad))
            c, s = math.cos(support["yaw"]), math.sin(support["yaw"])
            return self.add_object(tpl, support["x"] + c * lx - s * ly, support["y"] + s * lx + c * ly, support["yaw"] + lyaw, support["z"], support["room"])
        return None

    # ------------------------------------------------------------------ structure
    def build_structure(self) -> tuple[list[PointLight], list[Room]]:
        lay, rng, H = self.lay, self.rng, self.lay.height
        n = len(lay.rooms)
        floor_role = {"living": "floor_wood", "kitchen": "floor_tile", "bathroom": "floor_tile", "bedroom": "floor_carpet", "study": "floor_wood"}
        wall_mat = [self.material("wall") for _ in range(n)]
        outside_mat = self.material("wall")
        floor_mat = [self.material(floor_role.get(k, "floor_wood") if not (k == "bedroom" and rng.random() < 0.4) else "floor_wood") for k in lay.kinds]
        ceil_mat = self.material("ceiling")
        lamp_mat = self.material("lamp")
        window_mat = self.material("window")
        rooms = [Room(f"room{i}", lay.kinds[i], lay.rooms[i]) for i in range(n)]
        # Floors: one quad per room (wall footprints included, so door sills are floored).
        for i, (x0, y0, x1, y1) in enumerate(lay.rooms):
            inst = self.new_instance("floor", i)
            fx0, fy0 = (x0 - lay.outer_t if x0 < 1e-6 else x0), (y0 - lay.outer_t if y0 < 1e-6 else y0)
            fx1 = x1 + lay.outer_t if x1 > lay.width - 1e-6 else x1
            fy1 = y1 + lay.outer_t if y1 > lay.depth - 1e-6 else y1
            v, t = quad(np.array([[fx0, fy0, 0], [fx1, fy0, 0], [fx1, fy1, 0], [fx0, fy1, 0]]))
            self.mesh.add(v, t, inst, floor_mat[i])
        # Ceiling (facing down): one quad per room, so that each takes its own room's lamp.
        inst = self.new_instance("ceiling", None)
        T = lay.outer_t
        for (x0, y0, x1, y1) in lay.rooms:
            cx0, cy0 = (x0 - T if x0 < 1e-6 else x0), (y0 - T if y0 < 1e-6 else y0)
            cx1, cy1 = (x1 + T if x1 > lay.width - 1e-6 else x1), (y1 + T if y1 > lay.depth - 1e-6 else y1)
            v, t = quad(np.array([[cx0, cy0, H], [cx0, cy1, H], [cx1, cy1, H], [cx1, cy0, H]]))
            self.mesh.add(v, t, inst, ceil_mat)
        # Walls and lintels: faces take the material and instance of the room they face.
        wall_inst = [self.new_instance("wall", i) for i in range(n)]
        out_inst = self.new_instance("wall", None)
        boxes = [(r, 0.0, H) for r in lay.walls] + [(r, lay.door_height, H) for r in lay.lintels]
        for (x0, y0, x1, y1), z0, z1 in boxes:
            v, t = box_from_bounds((x0, y0, z0), (x1, y1, z1))
            tri = v[t]
            cen = tri.mean(1)
            nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
            probe = cen + nrm * 0.08
            for k in range(len(t)):
                r = lay.room_at(float(probe[k, 0]), float(probe[k, 1]))
                if r < 0 and z0 > 0:  # lintel underside: the door's rooms
                    r = lay.room_at(float(cen[k, 0]), float(cen[k, 1]))
                self.mesh.add(v, t[k:k + 1], wall_inst[r] if r >= 0 else out_inst, wall_mat[r] if r >= 0 else outside_mat)
        # Windows on outer walls, lamps on the ceiling.
        lights = []
        for i in range(n):
            x0, y0, x1, y1 = lay.interior(i)
            for side in lay.exterior_sides(i):
                if rng.random() < 0.25:
                    continue
                length = (x1 - x0) if side in "SN" else (y1 - y0)
                if length < 1.6:
                    continue
                ww = min(rng.uniform(0.8, 1.6), length - 0.6)
                a = rng.uniform(0.3 + ww / 2, length - 0.3 - ww / 2)
                z0, z1 = rng.uniform(0.8, 1.0), rng.uniform(1.9, min(2.2, H - 0.15))
                th = 0.01
                if side == "S":
                    lo, hi = (x0 + a - ww / 2, y0, z0), (x0 + a + ww / 2, y0 + th, z1)
                elif side == "N":
                    lo, hi = (x0 + a - ww / 2, y1 - th, z0), (x0 + a + ww / 2, y1, z1)
                elif side == "W":
                    lo, hi = (x0, y0 + a - ww / 2, z0), (x0 + th, y0 + a + ww / 2, z1)
                else:
                    lo, hi = (x1 - th, y0 + a - ww / 2, z0), (x1, y0 + a + ww / 2, z1)
                v, t = box_from_bounds(lo, hi)
                self.mesh.add(v, t, self.new_instance("window", i), window_mat)
                self.wall_items.append((i, side, a - ww / 2, a + ww / 2, z0, z1))
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            v, t = cylinder(0.2, 0.2, 0.04, 16, H - 0.04, (cx, cy))
            self.mesh.add(v, t, self.new_instance("ceiling lamp", i), lamp_mat)
            lights.append(PointLight((cx, cy, H - 0.3), lay.rooms[i]))
        return lights, rooms


def _task(b: _Builder, category: str) -> Template:
    names = list(TASK_TEMPLATES[category])
    name = b.style.pick_template(category, b.rng, names)
    return TASK_TEMPLATES[category][name](b.rng, float(b.rng.uniform(*b.style.size_range)))


def _dis(b: _Builder, category: str) -> Template:
    return DISTRACTOR_TEMPLATES[category](b.rng, float(b.rng.uniform(*b.style.size_range)))


def _free(b: _Builder, tpl: Template, p: float) -> Template:
    """``tpl`` standing free in the room (its back visible) with probability ``p`` (view-dependent styles only)."""
    if b.style.view is None or p <= 0 or not b.rng.random() < p:
        return tpl
    return dataclasses.replace(tpl, placement="free")


def _place_tv(b: _Builder, room: int) -> None:
    tv = _task(b, "tv")
    if tv.placement == "wall_mount":
        if b.place(tv, room) is not None:
            return
        tv = TASK_TEMPLATES["tv"]["stand"](b.rng, 1.0)
    cab = _dis(b, "tv cabinet")
    if cab.size[0] < tv.size[0] + 0.1:
        cab = DISTRACTOR_TEMPLATES["tv cabinet"](b.rng, 1.0)
    if b.style.view is not None:
        cab = _free(b, cab, b.style.view.free_tv)
    if b.place(cab, room, free_margin=0.5 if cab.placement == "free" else 0.0) is not None:
        b.place_on(tv, b.supports[-1], centred=True)


def _place_dining(b: _Builder, room: int) -> None:
    table = _task(b, "dining table")
    w, d, _ = table.size
    group = []
    ch = _dis(b, "chair")
    cd = ch.size[1]
    n_side = max(1, int(w // 0.6)) if table.name != "round" else 0
    if table.name == "round":
        k = int(b.rng.integers(2, 5))
        for i in range(k):
            a = i * 2 * math.pi / k
            r = w / 2 + cd / 2 - 0.1
            group.append((ch, r * math.cos(a), r * math.sin(a), a + math.pi / 2))
    else:
        for i in range(n_side):
            x = -w / 2 + (i + 0.5) * w / n_side
            for sy in (-1, 1):
                if b.rng.random() < 0.85:
                    group.append((ch, x, sy * (d / 2 + cd / 2 + 0.02), 0.0 if sy < 0 else math.pi))
        if b.rng.random() < 0.5:
            group.append((ch, w / 2 + cd / 2 + 0.02, 0.0, math.pi / 2))
    if not group:
        group.append((ch, 0.0, -(d / 2 + cd / 2 + 0.02), 0.0))
    if b.place(table, room, free_margin=0.5, group=group) is None:
        b.place(table, room, free_margin=0.3)
    if b.supports and b.instances[b.supports[-1]["owner"]].category == "dining table":
        sup = b.supports[-1]
        if b.rng.random() < 0.5:
            b.place_on(TASK_TEMPLATES["potted plant"]["small"](b.rng, 1.0), sup)
        for _ in range(int(b.rng.poisson(b.style.apartment.clutter))):
            b.place_on(_dis(b, "clutter"), sup)


def _maybe(b: _Builder, p: float) -> bool:
    return bool(b.rng.random() < p)


def _furnish(b: _Builder, room: int, kind: str, has_kitchen: bool) -> None:
    rng = b.rng

    def plant() -> Template:
        return _task(b, "potted plant")

    def couch() -> None:
        tpl = _task(b, "couch")
        if b.style.view is not None:
            tpl = _free(b, tpl, b.style.view.free_couch)
        if b.place(tpl, room, free_margin=0.5 if tpl.placement == "free" else 0.0) is None and tpl.placement == "free":
            b.place(dataclasses.replace(tpl, placement="wall"), room)

    if kind == "living":
        couch()
        _place_tv(b, room)
        if not has_kitchen:
            _place_dining(b, room)
        for _ in range(int(rng.integers(1, 3))):
            b.place(plant(), room)
        for cat, p in (("shelf", 0.6), ("lamp", 0.5), ("armchair", 0.5), ("cabinet", 0.3), ("box", 0.3), ("floor clutter", 0.4)):
            if _maybe(b, p):
                b.place(_dis(b, cat), room)
    elif kind == "kitchen":
        b.place(_dis(b, "counter"), room)
        if _maybe(b, 0.7):
            b.place(_dis(b, "fridge"), room)
        _place_dining(b, room)
        if _maybe(b, 0.7):
            b.place(plant(), room)
        if _maybe(b, 0.4):
            b.place(_dis(b, "cabinet"), room)
    elif kind == "bedroom":
        b.place(_task(b, "bed"), room)
        for _ in range(int(rng.integers(1, 3))):
            b.place(_dis(b, "nightstand"), room)
            if _maybe(b, 0.5):
                b.place_on(TASK_TEMPLATES["potted plant"]["small"](rng, 1.0) if _maybe(b, 0.5) else _dis(b, "clutter"), b.supports[-1])
        if _maybe(b, 0.7):
            b.place(_dis(b, "wardrobe"), room)
        if _maybe(b, 0.5):
            b.place(plant(), room)
        if _maybe(b, 0.3):
            _place_tv(b, room)
        for cat, p in (("chair", 0.3), ("box", 0.3), ("floor clutter", 0.3)):
            if _maybe(b, p):
                b.place(_dis(b, cat), room)
    elif kind == "bathroom":
        b.place(_task(b, "toilet"), room)
        b.place(_dis(b, "sink"), room)
        if _maybe(b, 0.5):
            b.place(_dis(b, "bathtub"), room)
        if _maybe(b, 0.4):
            b.place(TASK_TEMPLATES["potted plant"]["small"](rng, 1.0) if _maybe(b, 0.5) else plant(), room)
    else:  # study
        for cat, p in (("shelf", 0.9), ("cabinet", 0.6), ("chair", 0.6), ("box", 0.4)):
            if _maybe(b, p):
                b.place(_dis(b, cat), room)
        if _maybe(b, 0.7):
            b.place(plant(), room)
        if _maybe(b, 0.4):
            couch()
        if _maybe(b, 0.3):
            _place_tv(b, room)
    # Clutter on whatever surfaces this room got, then a rug.
    for sup in [s for s in b.supports if s["room"] == room]:
        for _ in range(int(rng.poisson(b.style.apartment.clutter * 0.6))):
            b.place_on(_dis(b, "clutter"), sup)
    if kind in ("living", "bedroom", "study") and _maybe(b, 0.7):
        b.place(_dis(b, "rug"), room, tries=20)
    if b.style.view is not None and b.style.view.occluders > 0:
        # Free-standing floor items that partly hide furniture from some viewpoints.
        for _ in range(int(rng.poisson(b.style.view.occluders))):
            cat = ("box", "floor clutter", "chair", "lamp", "stool")[int(rng.integers(5))]
            tpl = _dis(b, cat)
            b.place(dataclasses.replace(tpl, placement="free") if tpl.placement != "free" else tpl, room, tries=20)


def generate_apartment(seed: int, style: str | Style = "source", config: GeneratorConfig | None = None) -> Scene:
    """Generate a furnished apartment.

    Args:
        seed: random seed; the same seed and style always give the same scene.
        style: a style name (``source``, ``target``, ``shifted``, ``mild``, ``plain``, ``viewdep-source``,
            ``viewdep-target``) or a :class:`Style`.
        config: generator options.

    Returns:
        The scene, with its navigable floor computed.

    Raises:
        InputError: if no attempt produced every task class (only with ``require_all_classes``).
    """
    cfg = config or GeneratorConfig()
    st = get_style(style) if isinstance(style, str) else style
    ap = st.apartment
    last = None
    for attempt in range(cfg.attempts):
        rng = np.random.default_rng([int(seed), attempt, GENERATOR_VERSION])
        n_rooms = cfg.rooms if cfg.rooms is not None else int(rng.integers(ap.rooms[0], ap.rooms[1] + 1))
        lay = generate_layout(rng, float(rng.uniform(*ap.width_m)), float(rng.uniform(*ap.depth_m)), n_rooms,
                              float(rng.uniform(*ap.wall_height_m)), ap.min_room_m, ap.door_width_m)
        b = _Builder(st, rng, lay, cfg)
        lights, rooms = b.build_structure()
        has_kitchen = "kitchen" in lay.kinds
        order = sorted(range(len(lay.rooms)), key=lambda i: ["bathroom", "living", "kitchen", "bedroom", "study"].index(lay.kinds[i]))
        for i in order:
            _furnish(b, i, lay.kinds[i], has_kitchen)
        present = {inst.category for inst in b.instances.values()}
        missing = [c for c in DEFAULT_TASK_CLASSES if c not in present]
        last = (b, lights, rooms, lay, missing)
        if not missing or not cfg.require_all_classes:
            break
    assert last is not None
    b, lights, rooms, lay, missing = last
    if missing and cfg.require_all_classes:
        raise InputError(f"seed {seed}: could not place {', '.join(missing)} after {cfg.attempts} attempts; try another seed or more rooms")
    V, F, inst, mat = b.mesh.build()
    scene = Scene(
        vertices=V, triangles=F, tri_instance=inst, tri_material=mat, instances=b.instances, materials=b.materials,
        classes=DEFAULT_TASK_CLASSES, lights=lights, lighting=st.lighting, camera=st.camera,
        depth_noise=st.depth_noise, color_noise=st.color_noise, floor_z=0.0, rooms=rooms, view=st.view,
        meta={"style": st.name, "seed": int(seed), "attempt": attempt, "generator": f"lookaround-apartment-{GENERATOR_VERSION}",
              "size_m": [lay.width, lay.depth, lay.height], "doors": [d.__dict__ | {"rooms": list(d.rooms)} for d in lay.doors]},
    )
    scene.nav = compute_nav_grid(V, F, 0.0, cfg.nav_cell_m, 0.05, cfg.agent_height_m)
    return scene.validate()
