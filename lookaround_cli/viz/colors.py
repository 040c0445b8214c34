"""Colours for classes, instances and scalar values (RGB uint8)."""

from __future__ import annotations

import numpy as np

#: Class colours, index = label (0 = background, grey), then a qualitative palette (Tableau 10).
CLASS_PALETTE = np.array([
    (128, 128, 128), (31, 119, 180), (44, 160, 44), (255, 127, 14), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207), (127, 127, 127),
], np.uint8)


def class_colors(labels: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 colours of class labels (0 = background grey; the palette repeats after 10)."""
    labels = np.asarray(labels, np.int64)
    idx = np.where(labels <= 0, 0, (labels - 1) % (len(CLASS_PALETTE) - 1) + 1)
    return CLASS_PALETTE[idx]


def instance_colors(ids: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 distinct colours of instance ids (golden-ratio hues; -1 = grey)."""
    ids = np.asarray(ids, np.int64)
    h = (ids * 0.6180339887498949 + 0.13) % 1.0
    s = 0.65 + 0.3 * ((ids * 7) % 3) / 2.0
    v = np.full(h.shape, 0.95)
    rgb = _hsv_to_rgb(h, s, v)
    rgb[ids < 0] = 128
    return rgb


def _hsv_to_rgb(h: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    i = np.floor(h * 6).astype(np.int64) % 6
    f = h * 6 - np.floor(h * 6)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    r = np.choose(i, [v, q, p, p, t, v])
    g = np.choose(i, [t, v, v, q, p, p])
    b = np.choose(i, [p, p, t, v, v, q])
    return np.clip(np.stack([r, g, b], axis=-1) * 255 + 0.5, 0, 255).astype(np.uint8)


def scalar_colors(values: np.ndarray, vmin: float = 0.0, vmax: float | None = None, cmap: str = "viridis") -> np.ndarray:
    """(N, 3) uint8 colours of scalars through a matplotlib colormap (NaN = grey)."""
    import matplotlib

    v = np.asarray(values, np.float64)
    hi = float(np.nanmax(v)) if vmax is None and v.size and np.isfinite(v).any() else (vmax if vmax is not None else 1.0)
    span = hi - vmin if hi > vmin else 1.0
    t = np.clip((v - vmin) / span, 0, 1)
    rgba = matplotlib.colormaps[cmap](np.nan_to_num(t, nan=0.0))
    out = (rgba[..., :3] * 255 + 0.5).astype(np.uint8)
    out[~np.isfinite(v)] = 128
    return out
