"""Materials and procedural textures, evaluated per pixel from world coordinates (triplanar).

Textures are functions of the world position of the hit point, so a surface looks the same from
every viewpoint (3D-consistent), with no UV maps. Colours are stored as sRGB in [0, 1]; the
renderer converts them to linear light for shading and back with a lookup table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Texture kinds. ``emissive`` surfaces ignore lighting (lamps, windows); ``screen`` is a dark
#: glossy panel with a faint vertical gradient.
TEXTURE_KINDS: tuple[str, ...] = ("plain", "planks", "tiles", "fabric", "stripes", "marble", "emissive", "screen", "checker")
KIND_ID: dict[str, int] = {k: i for i, k in enumerate(TEXTURE_KINDS)}


@dataclass(frozen=True)
class Material:
    """A surface material.

    Attributes:
        rgb: base colour, sRGB in [0, 1].
        kind: one of :data:`TEXTURE_KINDS`.
        scale: pattern period (m): plank width, tile size, stripe period, noise cell.
        strength: pattern contrast in [0, 1].
        rgb2: secondary colour of the pattern (grout, second tile, stripe); default: darker base.
        seed: per-material offset of the noise so two objects of one colour still differ.
        specular: Blinn-Phong specular strength (0: matte, the original families).
        shininess: Blinn-Phong exponent.
        reflect: strength of the mirror reflection (0: none).
    """

    rgb: tuple[float, float, float]
    kind: str = "plain"
    scale: float = 0.5
    strength: float = 0.1
    rgb2: tuple[float, float, float] | None = None
    seed: int = 0
    specular: float = 0.0
    shininess: float = 0.0
    reflect: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KIND_ID:
            raise ValueError(f"unknown texture kind {self.kind!r}; choose one of {', '.join(TEXTURE_KINDS)}")

    def to_dict(self) -> dict:
        d = {"rgb": [round(float(c), 4) for c in self.rgb], "kind": self.kind, "scale": float(self.scale),
             "strength": float(self.strength), "seed": int(self.seed)}
        if self.rgb2 is not None:
            d["rgb2"] = [round(float(c), 4) for c in self.rgb2]
        for k in ("specular", "shininess", "reflect"):  # written only when set: matte scenes stay as they were
            if getattr(self, k):
                d[k] = float(getattr(self, k))
        return d

    @staticmethod
    def from_dict(d: dict) -> "Material":
        return Material(tuple(d["rgb"]), d.get("kind", "plain"), float(d.get("scale", 0.5)), float(d.get("strength", 0.1)),
                        tuple(d["rgb2"]) if d.get("rgb2") is not None else None, int(d.get("seed", 0)),
                        float(d.get("specular", 0.0)), float(d.get("shininess", 0.0)), float(d.get("reflect", 0.0)))


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB in [0, 1] -> linear light (any shape)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb_lut(size: int = 4096) -> np.ndarray:
    """(size,) uint8 table mapping linear light ``i / (size - 1)`` to 8-bit sRGB."""
    x = np.linspace(0.0, 1.0, size)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.clip(np.rint(y * 255.0), 0, 255).astype(np.uint8)


class MaterialTable:
    """Materials packed into arrays for vectorised per-pixel lookup (linear colours).

    Attributes:
        kind: (M + 1,) int texture kind ids; the last row is the "no hit" sentinel.
        base, second: (M + 1, 3) float32 linear colours.
        scale, strength, seed: (M + 1,) float32 parameters.
        specular, shininess, reflect: (M + 1,) float32 gloss parameters (0 on the sentinel row).
    """

    def __init__(self, materials: list[Material]) -> None:
        n = len(materials)
        self.kind = np.zeros(n + 1, np.int32)
        self.base = np.zeros((n + 1, 3), np.float32)
        self.second = np.zeros((n + 1, 3), np.float32)
        self.scale = np.ones(n + 1, np.float32)
        self.strength = np.zeros(n + 1, np.float32)
        self.seed = np.zeros(n + 1, np.float32)
        self.specular = np.zeros(n + 1, np.float32)
        self.shininess = np.zeros(n + 1, np.float32)
        self.reflect = np.zeros(n + 1, np.float32)
        for i, m in enumerate(materials):
            self.specular[i], self.shininess[i], self.reflect[i] = m.specular, m.shininess, m.reflect
            self.kind[i] = KIND_ID[m.kind]
            base = np.asarray(m.rgb, float)
            self.base[i] = srgb_to_linear(base)
            self.second[i] = srgb_to_linear(np.asarray(m.rgb2, float) if m.rgb2 is not None else base * 0.6)
            self.scale[i] = max(float(m.scale), 1e-3)
            self.strength[i] = float(m.strength)
            self.seed[i] = float(m.seed % 1009) * 7.31
        self.emissive = self.kind == KIND_ID["emissive"]
        self.glossy = (self.specular > 0) | (self.reflect > 0)
        self.inv_scale = (1.0 / self.scale).astype(np.float32)
        #: amplitude of the low-frequency brightness variation every pixel gets
        self.noise_amp = np.where(self.kind == KIND_ID["plain"], self.strength, 0.05).astype(np.float32)
        self.noise_amp[self.emissive] = 0.0
        self.noise_amp[-1] = 0.0


_TILE = 256  # texels per side of the noise tiles
_TEXELS_PER_UNIT = 8  # one pattern unit spans 8 texels, so the tiles repeat every 32 units


def _make_tiles() -> tuple[np.ndarray, np.ndarray]:
    """A smooth value-noise tile and a white-noise tile, (256, 256) float32 in [0, 1], fixed seed."""
    rng = np.random.default_rng(12345)
    coarse = rng.random((_TILE // _TEXELS_PER_UNIT, _TILE // _TEXELS_PER_UNIT))
    # Periodic smooth interpolation of the coarse lattice (smoothstep weights).
    x = (np.arange(_TILE) + 0.5) / _TEXELS_PER_UNIT - 0.5
    i0 = np.floor(x).astype(int) % coarse.shape[0]
    i1 = (i0 + 1) % coarse.shape[0]
    f = x - np.floor(x)
    f = f * f * (3 - 2 * f)
    rows = coarse[i0][:, None, :] * (1 - f)[:, None, None] + coarse[i1][:, None, :] * f[:, None, None]
    rows = rows[:, 0, :]
    smooth = rows[:, i0] * (1 - f)[None, :] + rows[:, i1] * f[None, :]
    smooth = (smooth - smooth.min()) / (smooth.max() - smooth.min())
    white = rng.random((_TILE, _TILE))
    return smooth.astype(np.float32).ravel(), white.astype(np.float32).ravel()


_SMOOTH, _WHITE = _make_tiles()
_OFFSET = np.float32(1 << 20)  # keeps texel coordinates positive before the integer cast


def _texel(a: np.ndarray, b: np.ndarray, per_unit: float) -> np.ndarray:
    ia = (a * np.float32(per_unit) + _OFFSET).astype(np.int32) & (_TILE - 1)
    ib = (b * np.float32(per_unit) + _OFFSET).astype(np.int32) & (_TILE - 1)
    return ib * _TILE + ia


def smooth_noise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smooth value noise in [0, 1] at float32 coordinates (feature size about 1 unit, period 32)."""
    return np.take(_SMOOTH, _texel(a, b, _TEXELS_PER_UNIT))


def cell_noise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """One uniform random value in [0, 1) per integer lattice cell (period 256 cells)."""
    return np.take(_WHITE, _texel(a, b, 1.0))


def albedo(mt: MaterialTable, mat: np.ndarray, pa: np.ndarray, pb: np.ndarray, pz: np.ndarray) -> np.ndarray:
    """Per-pixel linear albedo from procedural textures.

    Every pixel gets a low-frequency brightness variation (``plain`` materials: their strength;
    patterned ones: a faint 5 %); patterned kinds then blend towards their secondary colour.

    Args:
        mt: the packed materials.
        mat: (N,) material index per pixel (the sentinel row, index -1, means no hit).
        pa, pb: (N,) float32 in-plane texture coordinates (m) (triplanar: the two world axes most
            perpendicular to the surface normal).
        pz: (N,) float32 world z of the hit (m), for vertical gradients.

    Returns:
        (N, 3) float32 linear albedo.
    """
    kind = np.take(mt.kind, mat)
    inv = np.take(mt.inv_scale, mat)
    a = pa * inv
    a += np.take(mt.seed, mat)
    b = pb * inv
    f = smooth_noise(a * np.float32(2.0), b * np.float32(2.0))
    f -= np.float32(0.5)
    f *= np.take(mt.noise_amp, mat)
    f += np.float32(1.0)
    t = None
    present = np.flatnonzero(np.bincount(kind, minlength=len(TEXTURE_KINDS)))
    for k in present:
        name = TEXTURE_KINDS[int(k)]
        if name in ("plain", "emissive"):
            continue
        sel = np.flatnonzero(kind == k)
        if name == "screen":
            f[sel] = np.float32(1.0) + np.float32(0.6) * np.clip((pz[sel] - np.float32(0.5)) * np.float32(0.5), 0, 1)
            continue
        sa, sb = a[sel], b[sel]
        if name == "planks":
            row = np.floor(sb)
            plank = cell_noise(sa * np.float32(0.25) + row * np.float32(0.37), row)
            grain = smooth_noise(sa * np.float32(6.0), sb * np.float32(0.7))
            v = np.where(sb - row < np.float32(0.04), np.float32(1.0), np.float32(0.55) * plank + np.float32(0.35) * grain)
        elif name == "tiles":
            fa, fb = sa - np.floor(sa), sb - np.floor(sb)
            v = np.where((fa < 0.05) | (fb < 0.05), np.float32(1.0), np.float32(0.25) * cell_noise(sa, sb))
        elif name == "checker":
            par = ((sa + _OFFSET).astype(np.int32) + (sb + _OFFSET).astype(np.int32)) & 1
            v = par.astype(np.float32) * np.float32(0.9) + np.float32(0.1) * smooth_noise(sa * 3.0, sb * 3.0)
        elif name == "fabric":
            v = np.float32(0.5) * cell_noise(sa * np.float32(12.0), sb * np.float32(12.0)) + np.float32(0.5) * smooth_noise(sa * 4.0, sb * 4.0)
        elif name == "stripes":
            v = ((sa - np.floor(sa)) > np.float32(0.6)).astype(np.float32)
        elif name == "marble":
            n = smooth_noise(sa * 2.0, sb * 2.0) + np.float32(0.5) * smooth_noise(sa * 5.0, sb * 5.0)
            v = np.abs(np.sin((sa + sb) * np.float32(2.0) + np.float32(4.0) * n))
        else:  # pragma: no cover - kinds are validated
            continue
        if t is None:
            t = np.zeros(len(mat), np.float32)
        t[sel] = v * np.take(mt.strength, np.take(mat, sel))
    out = np.take(mt.base, mat, axis=0)
    if t is None:
        out *= f[:, None]
        return out
    out *= (f * (np.float32(1.0) - t))[:, None]
    out += np.take(mt.second, mat, axis=0) * t[:, None]
    return out
