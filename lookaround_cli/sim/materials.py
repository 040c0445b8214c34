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
    """

    rgb: tuple[float, float, float]
    kind: str = "plain"
    scale: float = 0.5
    strength: float = 0.1
    rgb2: tuple[float, float, float] | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in KIND_ID:
            raise ValueError(f"unknown texture kind {self.kind!r}; choose one of {', '.join(TEXTURE_KINDS)}")

    def to_dict(self) -> dict:
        d = {"rgb": [round(float(c), 4) for c in self.rgb], "kind": self.kind, "scale": float(self.scale),
             "strength": float(self.strength), "seed": int(self.seed)}
        if self.rgb2 is not None:
            d["rgb2"] = [round(float(c), 4) for c in self.rgb2]
        return d

    @staticmethod
    def from_dict(d: dict) -> "Material":
        return Material(tuple(d["rgb"]), d.get("kind", "plain"), float(d.get("scale", 0.5)), float(d.get("strength", 0.1)),
                        tuple(d["rgb2"]) if d.get("rgb2") is not None else None, int(d.get("seed", 0)))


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
    """

    def __init__(self, materials: list[Material]) -> None:
        n = len(materials)
        self.kind = np.zeros(n + 1, np.int32)
        self.base = np.zeros((n + 1, 3), np.float32)
        self.second = np.zeros((n + 1, 3), np.float32)
        self.scale = np.ones(n + 1, np.float32)
        self.strength = np.zeros(n + 1, np.float32)
        self.seed = np.zeros(n + 1, np.float32)
        for i, m in enumerate(materials):
            self.kind[i] = KIND_ID[m.kind]
            base = np.asarray(m.rgb, float)
            self.base[i] = srgb_to_linear(base)
            self.second[i] = srgb_to_linear(np.asarray(m.rgb2, float) if m.rgb2 is not None else base * 0.6)
            self.scale[i] = max(float(m.scale), 1e-3)
            self.strength[i] = float(m.strength)
            self.seed[i] = float(m.seed % 1009) * 7.31
        self.emissive = self.kind == KIND_ID["emissive"]


def _hash2(i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Integer-lattice hash -> float32 in [0, 1)."""
    h = (i.astype(np.int64) * 73856093) ^ (j.astype(np.int64) * 19349663)
    h = (h ^ (h >> 13)) * 1274126177
    return ((h >> 8) & 0xFFFF).astype(np.float32) * np.float32(1.0 / 65536.0)


def value_noise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smooth 2D value noise in [0, 1) at float32 coordinates (lattice period 1)."""
    ia, ib = np.floor(a), np.floor(b)
    fa, fb = a - ia, b - ib
    fa = fa * fa * (3 - 2 * fa)
    fb = fb * fb * (3 - 2 * fb)
    i0, j0 = ia.astype(np.int64), ib.astype(np.int64)
    n00, n10 = _hash2(i0, j0), _hash2(i0 + 1, j0)
    n01, n11 = _hash2(i0, j0 + 1), _hash2(i0 + 1, j0 + 1)
    return (n00 + (n10 - n00) * fa) * (1 - fb) + (n01 + (n11 - n01) * fa) * fb


def albedo(mt: MaterialTable, mat: np.ndarray, pa: np.ndarray, pb: np.ndarray, pz: np.ndarray) -> np.ndarray:
    """Per-pixel linear albedo from procedural textures.

    Args:
        mt: the packed materials.
        mat: (N,) material index per pixel (sentinel = no hit).
        pa, pb: (N,) float32 in-plane texture coordinates (m) (triplanar: the two world axes most
            perpendicular to the surface normal).
        pz: (N,) float32 world z of the hit (m), for vertical patterns.

    Returns:
        (N, 3) float32 linear albedo.
    """
    kind = mt.kind[mat]
    out = mt.base[mat].copy()
    for k in np.unique(kind):
        name = TEXTURE_KINDS[int(k)]
        if name in ("emissive",):
            continue
        sel = np.flatnonzero(kind == k)
        m = mat[sel]
        s = mt.scale[m]
        st = mt.strength[m]
        a = pa[sel] / s + mt.seed[m]
        b = pb[sel] / s
        if name == "plain":
            t = value_noise(a * 4.0, b * 4.0) - 0.5
            out[sel] *= (1.0 + st * t)[:, None]
            continue
        if name == "screen":
            t = np.clip((pz[sel] - 0.5) * 0.5, 0, 1)
            out[sel] *= (1.0 + 0.6 * t)[:, None]
            continue
        base, sec = out[sel], mt.second[m]
        if name == "planks":
            row = np.floor(b)
            plank = _hash2(row.astype(np.int64), np.floor(a * 0.25 + row * 0.37).astype(np.int64))
            grain = 0.5 + 0.5 * np.sin(a * 9.0 + 3.0 * value_noise(a * 0.7, b * 3.0))
            t = np.clip(0.55 * plank + 0.35 * grain, 0, 1)
            edge = (b - row) < 0.04
            t = np.where(edge, 1.0, t)
        elif name == "tiles":
            fa, fb = a - np.floor(a), b - np.floor(b)
            grout = (fa < 0.05) | (fb < 0.05)
            t = np.where(grout, 1.0, 0.25 * _hash2(np.floor(a).astype(np.int64), np.floor(b).astype(np.int64)))
        elif name == "checker":
            par = (np.floor(a).astype(np.int64) + np.floor(b).astype(np.int64)) & 1
            t = par.astype(np.float32) * 0.9 + 0.1 * value_noise(a * 3.0, b * 3.0)
        elif name == "fabric":
            w = (0.5 + 0.5 * np.sin(a * 40.0)) * (0.5 + 0.5 * np.sin(b * 40.0))
            t = 0.6 * w + 0.4 * value_noise(a * 6.0, b * 6.0)
        elif name == "stripes":
            t = (np.sin(a * 2 * np.pi) > 0.2).astype(np.float32)
        elif name == "marble":
            n = value_noise(a * 2.0, b * 2.0) + 0.5 * value_noise(a * 5.0, b * 5.0)
            t = np.abs(np.sin((a + b) * 2.0 + 4.0 * n))
        else:  # pragma: no cover - kinds are validated
            continue
        t = (t * st).astype(np.float32)[:, None]
        out[sel] = base * (1.0 - t) + sec * t
    return out
