"""Style families: everything that makes a "source" world look and measure unlike a "target" world.

A style fixes colour palettes and procedural textures per material role, which part templates the
furniture is built from (and their size range), the lighting, the camera (height, field of view)
and the sensor noise. The ``source`` family plays the role of the detector's training world (the
paper's COCO-pretrained detector) and ``target`` the robot's own environment; ``plain`` is an
untextured, noise-free family for tests.

The ``viewdep-source`` / ``viewdep-target`` family adds the causes that make a detector's errors
depend on the viewpoint (a :class:`ViewStyle`): glossy materials (Blinn-Phong highlights and
mirror reflections of windows and lamps on screens and metal), per-view auto-exposure and white
balance, veiling glare around bright windows and lamps, motion blur while turning, objects whose
backs and sides look unlike their fronts, free-standing furniture (seen from behind) and floor
clutter that partly occludes.
"""

from __future__ import annotations

import dataclasses

import copy
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.sim.materials import Material
from lookaround_cli.sim.noise import ColorNoiseConfig, DepthNoiseConfig

RGB = tuple[float, float, float]


def _c(*hexes: str) -> tuple[RGB, ...]:
    return tuple(tuple(int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4)) for h in hexes)  # type: ignore[misc]


@dataclass
class LightingStyle:
    """Lighting of a scene.

    Attributes:
        ambient: ambient light level (linear, relative).
        lamp_intensity: intensity of each room's ceiling lamp at 1 m (linear, relative).
        lamp_color: lamp colour (linear RGB gains).
        lamp_falloff_m: distance at which a lamp's light has halved (m).
        sun_direction: direction the window light travels (world, need not be unit).
        sun_intensity: intensity of that directional light (no shadows; it mimics daylight).
        sun_color: its colour.
        exposure: final gain before tone mapping.
        shadows: cast shadow rays towards the lamps (slower).
    """

    ambient: float = 0.35
    lamp_intensity: float = 0.9
    lamp_color: RGB = (1.0, 0.97, 0.92)
    lamp_falloff_m: float = 2.5
    sun_direction: tuple[float, float, float] = (0.4, 0.25, -0.9)
    sun_intensity: float = 0.35
    sun_color: RGB = (1.0, 1.0, 1.0)
    exposure: float = 1.0
    shadows: bool = False

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}

    @staticmethod
    def from_dict(d: dict) -> "LightingStyle":
        base = LightingStyle()
        kw: dict[str, Any] = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if hasattr(base, k)}
        return LightingStyle(**kw)


@dataclass
class ViewStyle:
    """View-dependent appearance and layout of the ``viewdep`` family (None on the other styles).

    Attributes:
        gloss: material role -> ``(specular, shininess, reflect)``: Blinn-Phong specular
            strength (linear, relative to the light), its exponent, and the strength of a mirror
            reflection (one ray per glossy pixel; picks up windows and lamps).
        emissive_gain: brightness of windows and lamps relative to white (> 1 saturates and glares).
        auto_exposure: strength of the per-view exposure (0 off, 1 full): the gain brings the mean
            luminance of the view to ``exposure_key``, within ``exposure_range``.
        exposure_key: target mean linear luminance in [0, 1].
        exposure_range: smallest and largest auto-exposure gain.
        white_balance: strength of the per-view grey-world white balance (0 off, 1 full).
        glare_threshold: linear luminance above which light spills into its neighbourhood.
        glare_strength: amount of the spilled light that is added back.
        glare_sigma_px: width of the glare halo at 320 px image width (px).
        exposure_s: shutter time (s) for motion blur while the camera turns (0: no blur).
        back_roles: task category -> material role of its back (local -y) faces.
        side_roles: task category -> material role of its side (local +-x) faces.
        free_couch: probability that a couch stands free in the room (its back visible) instead of
            against a wall.
        free_tv: probability that a TV's cabinet stands free in the room.
        occluders: mean number of extra free-standing floor items (boxes, baskets, chairs, lamps)
            per room, which partly hide furniture from some viewpoints.
    """

    gloss: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    emissive_gain: float = 1.0
    auto_exposure: float = 0.0
    exposure_key: float = 0.18
    exposure_range: tuple[float, float] = (0.5, 2.5)
    white_balance: float = 0.0
    glare_threshold: float = 1.0
    glare_strength: float = 0.0
    glare_sigma_px: float = 12.0
    exposure_s: float = 0.0
    back_roles: dict[str, str] = field(default_factory=dict)
    side_roles: dict[str, str] = field(default_factory=dict)
    free_couch: float = 0.0
    free_tv: float = 0.0
    occluders: float = 0.0

    def to_dict(self) -> dict:
        return {k: ({kk: list(vv) if isinstance(vv, tuple) else vv for kk, vv in v.items()} if isinstance(v, dict)
                    else list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}

    @staticmethod
    def from_dict(d: dict) -> "ViewStyle":
        base = ViewStyle()
        kw = {}
        for k, v in d.items():
            if not hasattr(base, k):
                continue
            if k == "gloss":
                v = {r: tuple(float(x) for x in g) for r, g in v.items()}
            elif isinstance(v, list):
                v = tuple(v)
            kw[k] = v
        return ViewStyle(**kw)


@dataclass
class CameraStyle:
    """Camera mounting and optics.

    Attributes:
        height_m: optical centre above the floor (m); the paper's Habitat setting is 0.88.
        hfov_deg: horizontal field of view (degrees); the paper's setting is 79.
        pitch_deg: downward tilt (degrees, positive looks down).
        width, height: default image size (px).
    """

    height_m: float = 0.88
    hfov_deg: float = 79.0
    pitch_deg: float = 0.0
    width: int = 320
    height: int = 240


@dataclass
class ApartmentStyle:
    """Ranges the apartment generator samples from (metres).

    Attributes:
        width_m, depth_m: outer size ranges.
        rooms: inclusive range of the number of rooms.
        wall_height_m: ceiling height range.
        door_width_m: door width range.
        min_room_m: smallest room side.
        clutter: mean number of clutter items per support surface.
    """

    width_m: tuple[float, float] = (8.0, 11.0)
    depth_m: tuple[float, float] = (6.5, 9.0)
    rooms: tuple[int, int] = (4, 6)
    wall_height_m: tuple[float, float] = (2.5, 2.8)
    door_width_m: tuple[float, float] = (0.85, 1.0)
    min_room_m: float = 2.5
    clutter: float = 1.5


@dataclass
class Style:
    """A style family.

    Attributes:
        name: family name.
        description: one line for people.
        palettes: material role -> candidate sRGB colours.
        textures: material role -> candidate ``(kind, scale_m, strength)`` patterns.
        color_jitter: relative random change of each picked colour.
        templates: task or distractor category -> {template name: weight}.
        size_range: relative scale range applied to object dimensions.
        lighting: the lighting.
        camera: the camera.
        depth_noise, color_noise: the sensor noise.
        apartment: the layout ranges.
        view: view-dependent appearance and layout (None: none, the original families).
    """

    name: str
    description: str
    palettes: dict[str, tuple[RGB, ...]]
    textures: dict[str, tuple[tuple[str, float, float], ...]]
    color_jitter: float = 0.06
    templates: dict[str, dict[str, float]] = field(default_factory=dict)
    size_range: tuple[float, float] = (0.9, 1.1)
    lighting: LightingStyle = field(default_factory=LightingStyle)
    camera: CameraStyle = field(default_factory=CameraStyle)
    depth_noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    color_noise: ColorNoiseConfig = field(default_factory=ColorNoiseConfig)
    apartment: ApartmentStyle = field(default_factory=ApartmentStyle)
    view: ViewStyle | None = None

    def material(self, role: str, rng: np.random.Generator) -> Material:
        """Sample a material for a role (``wall``, ``fabric``, ``foliage``...).

        Unknown roles fall back to ``misc``.
        """
        pal = self.palettes.get(role) or self.palettes["misc"]
        tex = self.textures.get(role) or (("plain", 0.5, 0.1),)
        rgb = np.asarray(pal[int(rng.integers(len(pal)))], float)
        rgb = np.clip(rgb * (1.0 + self.color_jitter * rng.standard_normal(3)), 0.0, 1.0)
        kind, scale, strength = tex[int(rng.integers(len(tex)))]
        if kind == "emissive":
            return Material(tuple(rgb), "emissive", 1.0, 0.0)
        second = None
        if kind in ("tiles", "checker", "stripes"):
            alt = np.asarray(pal[int(rng.integers(len(pal)))], float)
            second = tuple(np.clip(0.5 * alt + 0.5 * rgb * 0.55, 0, 1)) if kind != "tiles" else tuple(np.clip(rgb * 0.6 + 0.25, 0, 1))
        gloss = self.view.gloss.get(role, (0.0, 0.0, 0.0)) if self.view is not None else (0.0, 0.0, 0.0)
        return Material((float(rgb[0]), float(rgb[1]), float(rgb[2])), kind, float(scale * rng.uniform(0.8, 1.25)), float(strength),
                        second, int(rng.integers(1 << 20)), *(float(g) for g in gloss))

    def pick_template(self, category: str, rng: np.random.Generator, available: list[str]) -> str:
        """Choose a template of ``category`` by this style's weights (uniform when unset)."""
        w = self.templates.get(category, {})
        weights = np.array([float(w.get(t, 1.0 if not w else 0.0)) for t in available])
        if weights.sum() <= 0:
            weights = np.ones(len(available))
        return available[int(rng.choice(len(available), p=weights / weights.sum()))]


_SOURCE = Style(
    name="source",
    description="bright, clean apartments: white walls, wood floors, saturated fabrics, neutral light, low noise",
    palettes={
        "wall": _c("ECE9E1", "F5F5F0", "DCE4EB", "EEE2CE", "E6EEE2"),
        "ceiling": _c("F8F8F6"),
        "floor_wood": _c("A06E46", "B98C5F", "8C5F3C", "C8A070"),
        "floor_tile": _c("DCDCD7", "C8CDD2", "E6E0D2"),
        "floor_carpet": _c("BEB4A5", "AAAFB9", "C8BEAA"),
        "fabric": _c("3C5A96", "963232", "78787D", "467A5A", "C8BEAA", "2F4F6F"),
        "leather": _c("5A3C28", "2A2A2A", "7A4A2A"),
        "wood": _c("AA784B", "BE9664", "785537", "D2B48C"),
        "wood_dark": _c("503723", "3C2D23", "5A4030"),
        "metal": _c("AAAAAF", "3C3C41", "C8C8C8"),
        "ceramic": _c("F5F5F5", "EBEBE6"),
        "foliage": _c("3C8C32", "287828", "5AA03C", "2E6B2E"),
        "trunk": _c("6B4A2B", "5A3D22"),
        "pot": _c("B45A3C", "E6E6E6", "3C3C3C", "96785A"),
        "soil": _c("3A2A1E"),
        "screen": _c("0F0F14", "141418"),
        "bedding": _c("E6E6EB", "7896C8", "C87878", "A0BEA0", "D2C8B4"),
        "pillow": _c("FAFAFA", "DCC8B4", "C8D2E6"),
        "rug": _c("963C32", "3C5078", "BEAA82", "5A7850"),
        "misc": _c("C83C3C", "3C78C8", "E6C832", "46A046", "8C8C8C", "D2B48C", "6E4696", "F0F0F0"),
        "book": _c("B43232", "3250A0", "329650", "D2AA3C", "6E3C8C", "E6E6E6", "282828"),
        "window": _c("D2E6FF", "C8DCF5"),
        "lamp": _c("FFFAEB"),
        "shade": _c("F0E6D2", "FAFAF5", "D2C8B4"),
    },
    textures={
        "wall": (("plain", 0.6, 0.08),),
        "ceiling": (("plain", 0.8, 0.04),),
        "floor_wood": (("planks", 0.18, 0.5),),
        "floor_tile": (("tiles", 0.45, 0.5),),
        "floor_carpet": (("fabric", 0.3, 0.25),),
        "fabric": (("fabric", 0.25, 0.3), ("plain", 0.4, 0.15)),
        "leather": (("plain", 0.3, 0.2),),
        "wood": (("planks", 0.12, 0.35), ("plain", 0.3, 0.15)),
        "wood_dark": (("planks", 0.1, 0.3),),
        "foliage": (("marble", 0.08, 0.5),),
        "bedding": (("fabric", 0.2, 0.25), ("plain", 0.5, 0.1)),
        "rug": (("fabric", 0.15, 0.4), ("stripes", 0.3, 0.5)),
        "window": (("emissive", 1.0, 0.0),),
        "lamp": (("emissive", 1.0, 0.0),),
        "screen": (("screen", 1.0, 0.0),),
        "shade": (("fabric", 0.2, 0.2),),
    },
    color_jitter=0.05,
    templates={
        "couch": {"sofa": 3, "loveseat": 2, "sectional": 1, "modern": 1},
        "potted plant": {"bush": 3, "tall": 2, "snake": 1, "small": 1},
        "bed": {"double": 3, "single": 2, "platform": 1},
        "toilet": {"floor": 4, "compact": 2, "wallhung": 1},
        "tv": {"stand": 3, "legs": 2, "wall": 1, "crt": 0},
        "dining table": {"rect4": 3, "round": 2, "trestle": 1},
    },
    size_range=(0.92, 1.08),
    lighting=LightingStyle(ambient=0.32, lamp_intensity=1.0, lamp_color=(1.0, 0.98, 0.95), sun_direction=(0.5, 0.3, -0.8),
                           sun_intensity=0.35, exposure=1.05),
    camera=CameraStyle(height_m=0.88, hfov_deg=79.0),
    depth_noise=DepthNoiseConfig(sigma_base_m=0.0005, sigma_quadratic=0.001, edge_dropout=0.2, random_dropout=0.0005),
    color_noise=ColorNoiseConfig(read_std=0.003, shot_std=0.006, exposure_jitter=0.02),
)

_TARGET = Style(
    name="target",
    description="dim, warm, patterned homes: coloured and striped walls, tiles and carpet, muted fabrics, "
                "other furniture shapes, higher camera, narrower lens, noisier sensor",
    palettes={
        "wall": _c("46606A", "B49650", "5F5A55", "96554F", "6F7F5A", "8A7A9A"),
        "ceiling": _c("E6DCC8", "D2CDC3"),
        "floor_wood": _c("4A3020", "5A3A28", "6A4A35"),
        "floor_tile": _c("2E2E33", "B4AA96", "7A2E2A", "3C4A5A"),
        "floor_carpet": _c("5A6478", "6E5A50", "4A5A4A"),
        "fabric": _c("B4962D", "6B7A3C", "6E3C5A", "A0826E", "3C4650", "8C4A2D"),
        "leather": _c("B4824B", "8C5A32", "D2A064"),
        "wood": _c("3C2819", "5A3C28", "A08C6E", "2A2A2A"),
        "wood_dark": _c("1E1E1E", "32281E"),
        "metal": _c("B4963C", "2A2A2A", "8C8C96"),
        "ceramic": _c("E6DCC3", "1E1E1E", "B4C8C8"),
        "foliage": _c("4A5A28", "5A3C5A", "6E7A32", "2E4A3C"),
        "trunk": _c("3A2A1A", "8A7A6A"),
        "pot": _c("8C3C28", "2A3C5A", "C8B496", "5A5A32"),
        "soil": _c("2A201A"),
        "screen": _c("1E1E28", "28283A"),
        "bedding": _c("6E3C3C", "3C5A5A", "B4A082", "5A506E", "8C8C6E"),
        "pillow": _c("B4963C", "6E3C5A", "DCD2BE"),
        "rug": _c("6E2828", "282850", "A08C50", "3C3C3C"),
        "misc": _c("A03C28", "284664", "C8A028", "3C6E3C", "5A5A5A", "8C7050", "502850", "C8C8B4"),
        "book": _c("6E2828", "283C6E", "3C5A32", "A08228", "3C1E3C", "B4AA96", "1E1E1E"),
        "window": _c("FFE6BE", "F0D2AA"),
        "lamp": _c("FFD296"),
        "shade": _c("B48C50", "6E3C28", "DCC8A0"),
    },
    textures={
        "wall": (("stripes", 0.25, 0.35), ("marble", 0.8, 0.25), ("plain", 0.5, 0.2), ("checker", 0.15, 0.2)),
        "ceiling": (("plain", 0.5, 0.1),),
        "floor_wood": (("planks", 0.09, 0.7),),
        "floor_tile": (("checker", 0.35, 0.8), ("tiles", 0.25, 0.6)),
        "floor_carpet": (("marble", 0.5, 0.3), ("fabric", 0.12, 0.5)),
        "fabric": (("stripes", 0.12, 0.5), ("checker", 0.08, 0.4), ("fabric", 0.08, 0.6), ("marble", 0.3, 0.3)),
        "leather": (("marble", 0.2, 0.25),),
        "wood": (("planks", 0.06, 0.6), ("marble", 0.3, 0.3)),
        "wood_dark": (("planks", 0.05, 0.5),),
        "ceramic": (("plain", 0.2, 0.05), ("tiles", 0.1, 0.3)),
        "foliage": (("stripes", 0.04, 0.5), ("marble", 0.05, 0.7)),
        "pot": (("stripes", 0.05, 0.6), ("checker", 0.05, 0.5), ("plain", 0.2, 0.2)),
        "bedding": (("checker", 0.15, 0.5), ("stripes", 0.1, 0.5), ("fabric", 0.1, 0.5)),
        "rug": (("checker", 0.2, 0.6), ("marble", 0.2, 0.5)),
        "window": (("emissive", 1.0, 0.0),),
        "lamp": (("emissive", 1.0, 0.0),),
        "screen": (("screen", 1.0, 0.0),),
        "shade": (("stripes", 0.05, 0.4),),
    },
    color_jitter=0.1,
    templates={
        "couch": {"sofa": 1, "loveseat": 1, "sectional": 3, "modern": 3},
        "potted plant": {"bush": 1, "tall": 2, "snake": 3, "small": 2},
        "bed": {"double": 1, "single": 1, "platform": 3},
        "toilet": {"floor": 1, "compact": 2, "wallhung": 3},
        "tv": {"stand": 1, "legs": 1, "wall": 3, "crt": 2},
        "dining table": {"rect4": 1, "round": 3, "trestle": 2},
    },
    size_range=(0.85, 1.2),
    lighting=LightingStyle(ambient=0.18, lamp_intensity=0.8, lamp_color=(1.0, 0.8, 0.55), lamp_falloff_m=2.0,
                           sun_direction=(-0.7, 0.6, -0.4), sun_intensity=0.55, sun_color=(1.0, 0.9, 0.75), exposure=0.95,
                           shadows=True),
    camera=CameraStyle(height_m=1.05, hfov_deg=69.0, pitch_deg=8.0),
    depth_noise=DepthNoiseConfig(sigma_base_m=0.002, sigma_quadratic=0.0035, max_range_m=6.0, far_dropout_start_m=4.0,
                                 edge_dropout=0.7, random_dropout=0.005),
    color_noise=ColorNoiseConfig(read_std=0.012, shot_std=0.025, exposure_jitter=0.06, white_balance=(1.06, 1.0, 0.9),
                                 saturation=0.85, blur_sigma_px=0.6, vignette=0.25, jpeg_quality=80),
    apartment=ApartmentStyle(width_m=(7.5, 10.5), depth_m=(6.0, 8.5), wall_height_m=(2.4, 2.9), clutter=2.5),
)

_PLAIN = Style(
    name="plain",
    description="untextured, evenly lit, noise-free (for tests)",
    palettes={k: (v[0],) for k, v in _SOURCE.palettes.items()},
    textures={"window": (("emissive", 1.0, 0.0),), "lamp": (("emissive", 1.0, 0.0),)},
    color_jitter=0.0,
    templates={},
    size_range=(1.0, 1.0),
    lighting=LightingStyle(ambient=0.5, lamp_intensity=0.5, sun_intensity=0.2),
    camera=CameraStyle(),
    depth_noise=DepthNoiseConfig(enabled=False),
    color_noise=ColorNoiseConfig(enabled=False),
)

# A milder domain shift than ``target``: the source family's colours and textures, but target-style
# furniture shapes and sizes, light, camera and sensor noise. The compact detector trained on source
# scenes keeps about half of its mAP@50 here (13.6 against 28.4, benchmarks/results/domain_gap.md),
# a detector that is often right but inconsistent, as the paper's COCO detector in Gibson scenes; on
# ``target`` it keeps a third (9.5) and its pseudo-labels are almost all wrong, too little for any
# label-free method to start from. Table I explores and tests in this family.
_SHIFTED = dataclasses.replace(
    _SOURCE, name="shifted",
    description="source-style colours and textures with target-style furniture shapes, light, camera and sensor noise",
    templates=_TARGET.templates, size_range=_TARGET.size_range, lighting=_TARGET.lighting, camera=_TARGET.camera,
    depth_noise=_TARGET.depth_noise, color_noise=_TARGET.color_noise)

# A milder shift still: source-style scenes (colours, textures, furniture shapes) under target-style
# light, camera and sensor noise. The compact detector keeps about three quarters of its source
# mAP@50 here (21.2 against 28.4, the "source + target light, camera, noise" row of
# benchmarks/results/domain_gap.md), nearer the paper's regime (its Mask R-CNN: 40.33 in Gibson against
# a box AP50 of about 60 on COCO, roughly two thirds) than ``shifted``; the Table I ablation
# benchmarks/table1_mild_gap.yaml runs in it.
_MILD = dataclasses.replace(
    _SOURCE, name="mild",
    description="source-style scenes under target-style light, camera and sensor noise",
    lighting=_TARGET.lighting, camera=_TARGET.camera, depth_noise=_TARGET.depth_noise, color_noise=_TARGET.color_noise)

# The view-dependent family (issue 19): the same world looks and reads differently from different
# viewpoints, for the reasons real photos do. ``viewdep-source`` is the off-the-shelf detector's
# training world (it is trained on photo-like views only, see :mod:`lookaround_cli.sim.photo_views`);
# ``viewdep-target`` is the robot's world: the same furniture and colours (the gap is the viewpoint,
# not the decor) under dimmer, warmer lamps, seen from the robot's low camera with a noisier sensor.
_VIEW = ViewStyle(
    gloss={"leather": (0.5, 40.0, 0.0), "metal": (0.9, 60.0, 0.35), "ceramic": (0.7, 80.0, 0.15),
           "screen": (1.2, 120.0, 0.55), "wood": (0.25, 25.0, 0.0), "wood_dark": (0.3, 30.0, 0.0),
           "floor_tile": (0.35, 60.0, 0.0), "floor_wood": (0.2, 30.0, 0.0), "pot": (0.3, 30.0, 0.0),
           "tv_back": (0.4, 20.0, 0.0), "foliage": (0.15, 12.0, 0.0)},
    emissive_gain=3.0, auto_exposure=0.85, exposure_key=0.2, exposure_range=(0.35, 3.0), white_balance=0.7,
    glare_threshold=0.9, glare_strength=0.35, glare_sigma_px=14.0, exposure_s=0.012,
    back_roles={"couch": "couch_back", "tv": "tv_back", "toilet": "toilet_back", "bed": "bed_back"},
    side_roles={"couch": "couch_side", "tv": "tv_back"},
    free_couch=0.6, free_tv=0.35, occluders=2.0)

_VIEWDEP_SOURCE = dataclasses.replace(
    _SOURCE, name="viewdep-source",
    description="source-style apartments with view-dependent appearance (gloss, auto-exposure, white balance, glare, "
                "motion blur), objects whose backs differ from their fronts, free-standing furniture and floor clutter",
    palettes=dict(_SOURCE.palettes,
                  couch_back=_c("B4AA96", "8C8C8C", "D2C8B4", "5A5A55"),
                  couch_side=_c("AA9A82", "6E6E73", "3C3C3C"),
                  tv_back=_c("2A2A2A", "D2D2D2", "505055"),
                  toilet_back=_c("C8C8C3", "B4B4AF"),
                  bed_back=_c("8C6E50", "B4A08C", "3C3228")),
    textures=dict(_SOURCE.textures,
                  couch_back=(("plain", 0.5, 0.1), ("fabric", 0.3, 0.3)),
                  couch_side=(("plain", 0.5, 0.15),),
                  tv_back=(("stripes", 0.03, 0.35), ("plain", 0.3, 0.1)),
                  toilet_back=(("plain", 0.3, 0.05),),
                  bed_back=(("planks", 0.1, 0.4), ("plain", 0.4, 0.1))),
    lighting=LightingStyle(ambient=0.25, lamp_intensity=1.0, lamp_color=(1.0, 0.9, 0.75), sun_direction=(0.5, 0.3, -0.8),
                           sun_intensity=0.4, sun_color=(0.85, 0.92, 1.1), exposure=1.0),
    apartment=dataclasses.replace(_SOURCE.apartment, clutter=2.0),
    view=_VIEW)

_VIEWDEP_TARGET = dataclasses.replace(
    _VIEWDEP_SOURCE, name="viewdep-target",
    description="viewdep-source apartments under dimmer, warmer lamps, seen by a robot camera (0.88 m, 79 degrees) "
                "with a noisier sensor",
    lighting=LightingStyle(ambient=0.2, lamp_intensity=0.9, lamp_color=(1.0, 0.82, 0.6), lamp_falloff_m=2.2,
                           sun_direction=(-0.6, 0.5, -0.6), sun_intensity=0.45, sun_color=(0.85, 0.92, 1.1), exposure=1.0),
    camera=CameraStyle(height_m=0.88, hfov_deg=79.0, pitch_deg=0.0),
    depth_noise=_TARGET.depth_noise,
    color_noise=ColorNoiseConfig(read_std=0.01, shot_std=0.02, exposure_jitter=0.0, vignette=0.2))

STYLES: dict[str, Style] = {s.name: s for s in (_SOURCE, _TARGET, _SHIFTED, _MILD, _PLAIN, _VIEWDEP_SOURCE, _VIEWDEP_TARGET)}


def get_style(name: str) -> Style:
    """A fresh copy of a registered style.

    Raises:
        InputError: for an unknown style name.
    """
    if name not in STYLES:
        raise InputError(f"unknown style {name!r}; choose one of: {', '.join(STYLES)}")
    return copy.deepcopy(STYLES[name])
