"""Sensor noise models for the simulated RGB-D camera.

Depth: range-dependent Gaussian noise (structured-light/stereo-like: sigma grows with z squared),
missing pixels at depth discontinuities, beyond a maximum range (with a soft fall-off) and at
random. Colour: per-frame exposure jitter, white balance, shot and read noise, optional blur and
vignetting. Both keep the conventions of the rest of the package: depth (H, W) float32 metres with
0 = invalid, colour (H, W, 3) uint8 RGB.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np


@dataclass
class DepthNoiseConfig:
    """Depth noise parameters.

    Attributes:
        enabled: apply any noise at all.
        sigma_base_m: constant part of the standard deviation (m).
        sigma_quadratic: quadratic part: ``sigma(z) = sigma_base_m + sigma_quadratic * z**2`` (1/m).
        min_range_m: closer pixels are invalid (m).
        max_range_m: farther pixels are invalid (m).
        far_dropout_start_m: beyond this range pixels go missing with a probability that rises
            linearly to 1 at ``max_range_m``.
        edge_threshold_rel: a depth jump to a 4-neighbour larger than this fraction of z
            marks an edge pixel.
        edge_dropout: probability that an edge pixel is missing.
        random_dropout: probability that any pixel is missing.
    """

    enabled: bool = True
    sigma_base_m: float = 0.001
    sigma_quadratic: float = 0.0015
    min_range_m: float = 0.2
    max_range_m: float = 10.0
    far_dropout_start_m: float = 7.0
    edge_threshold_rel: float = 0.05
    edge_dropout: float = 0.5
    random_dropout: float = 0.001


@dataclass
class ColorNoiseConfig:
    """Colour noise parameters (intensities in [0, 1]).

    Attributes:
        enabled: apply any noise at all.
        read_std: standard deviation of signal-independent noise.
        shot_std: standard deviation of signal-dependent noise at full intensity (scales with sqrt).
        exposure_jitter: standard deviation of the per-frame gain (relative).
        white_balance: per-channel gains (R, G, B).
        saturation: 1 keeps colours, < 1 washes them out, > 1 boosts them.
        blur_sigma_px: Gaussian blur (px), 0 for none.
        vignette: relative darkening in the image corners.
        jpeg_quality: when set, the image goes through JPEG compression at this quality.
    """

    enabled: bool = True
    read_std: float = 0.004
    shot_std: float = 0.01
    exposure_jitter: float = 0.02
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    saturation: float = 1.0
    blur_sigma_px: float = 0.0
    vignette: float = 0.0
    jpeg_quality: int | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def depth_edges(depth: np.ndarray, rel_threshold: float) -> np.ndarray:
    """(H, W) bool: pixels whose depth differs from a 4-neighbour by more than ``rel_threshold * z``.

    Invalid (0) neighbours count as edges too, so holes grow a little, as on real sensors.
    """
    d = depth
    e = np.zeros(d.shape, bool)
    thr = rel_threshold * np.maximum(d, 1e-3)
    dx = np.abs(np.diff(d, axis=1))
    dy = np.abs(np.diff(d, axis=0))
    e[:, 1:] |= dx > thr[:, 1:]
    e[:, :-1] |= dx > thr[:, :-1]
    e[1:, :] |= dy > thr[1:, :]
    e[:-1, :] |= dy > thr[:-1, :]
    return e & (d > 0)


class NoisePool:
    """Pre-drawn standard-normal and uniform samples, served at random offsets.

    Drawing fresh Gaussian noise for every pixel of every frame costs more than rendering; a pool
    a few frames long, read from a random offset each time, is statistically the same for
    per-pixel sensor noise and much cheaper.

    Args:
        rng: random generator (also picks the offsets).
        size: pool length (samples).
    """

    def __init__(self, rng: np.random.Generator, size: int = 1 << 20) -> None:
        self.rng = rng
        self.normal = rng.standard_normal(size, dtype=np.float32)
        self.uniform = rng.random(size, dtype=np.float32)

    def _take(self, pool: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        n = int(np.prod(shape))
        if n > len(pool) // 2:
            return (self.rng.standard_normal(shape, dtype=np.float32) if pool is self.normal
                    else self.rng.random(shape, dtype=np.float32))
        o = int(self.rng.integers(len(pool) - n))
        return pool[o:o + n].reshape(shape)

    def standard_normal(self, shape: tuple[int, ...]) -> np.ndarray:
        return self._take(self.normal, shape)

    def random(self, shape: tuple[int, ...]) -> np.ndarray:
        return self._take(self.uniform, shape)


def _normal(rng, shape):
    return rng.standard_normal(shape) if isinstance(rng, NoisePool) else rng.standard_normal(shape, dtype=np.float32)


def _uniform(rng, shape):
    return rng.random(shape) if isinstance(rng, NoisePool) else rng.random(shape, dtype=np.float32)


def apply_depth_noise(depth: np.ndarray, rng: "np.random.Generator | NoisePool", cfg: DepthNoiseConfig) -> np.ndarray:
    """Noisy copy of a clean depth image.

    Args:
        depth: (H, W) float32 clean depth (m), 0 = no hit.
        rng: random generator or a :class:`NoisePool`.
        cfg: noise parameters.

    Returns:
        (H, W) float32 depth (m), 0 = invalid.
    """
    d = np.asarray(depth, np.float32)
    out = d.copy()
    valid = (d >= cfg.min_range_m) & (d <= cfg.max_range_m)
    if not cfg.enabled:
        return np.where(valid, out, 0).astype(np.float32)
    sigma = np.float32(cfg.sigma_base_m) + np.float32(cfg.sigma_quadratic) * d * d
    out += sigma * _normal(rng, d.shape)
    u = _uniform(rng, d.shape)
    drop = u < cfg.random_dropout
    if cfg.edge_dropout > 0:
        drop |= depth_edges(d, cfg.edge_threshold_rel) & (_uniform(rng, d.shape) < cfg.edge_dropout)
    if cfg.max_range_m > cfg.far_dropout_start_m:
        p_far = np.clip((d - cfg.far_dropout_start_m) / (cfg.max_range_m - cfg.far_dropout_start_m), 0, 1)
        drop |= u > 1.0 - p_far * (1.0 - cfg.random_dropout)
    out[~valid | drop] = 0
    out[out < 0] = 0
    return out


@functools.lru_cache(maxsize=8)
def _vignette(h: int, w: int, strength: float) -> np.ndarray:
    """(H, W) float32 vignetting gain (computed once per image size and strength)."""
    yy, xx = np.ogrid[:h, :w]
    r2 = ((xx - (w - 1) / 2) / (w / 2)) ** 2 + ((yy - (h - 1) / 2) / (h / 2)) ** 2
    out = (1.0 - strength * np.clip(r2 / 2.0, 0, 1)).astype(np.float32)
    out.setflags(write=False)
    return out


def apply_color_noise(rgb: np.ndarray, rng: "np.random.Generator | NoisePool", cfg: ColorNoiseConfig) -> np.ndarray:
    """Noisy copy of a clean colour image.

    Args:
        rgb: (H, W, 3) uint8 RGB.
        rng: random generator or a :class:`NoisePool`.
        cfg: noise parameters.

    Returns:
        (H, W, 3) uint8 RGB.
    """
    if not cfg.enabled:
        return rgb
    x = rgb.astype(np.float32) * np.float32(1.0 / 255.0)
    h, w = x.shape[:2]
    jitter = float(rng.rng.standard_normal()) if isinstance(rng, NoisePool) else float(rng.standard_normal())
    gain = np.asarray(cfg.white_balance, np.float32) * np.float32(1.0 + cfg.exposure_jitter * jitter)
    x *= gain
    if cfg.saturation != 1.0:
        grey = x.mean(axis=2, keepdims=True)
        x = grey + (x - grey) * np.float32(cfg.saturation)
    if cfg.vignette > 0:
        x *= _vignette(h, w, float(cfg.vignette))[:, :, None]
    if cfg.blur_sigma_px > 0:
        x = cv2.GaussianBlur(x, (0, 0), cfg.blur_sigma_px).astype(np.float32, copy=False)
    n = _normal(rng, x.shape)
    x += n * (np.float32(cfg.read_std) + np.float32(cfg.shot_std) * np.sqrt(np.clip(x, 0, 1)))
    out = np.clip(x * 255.0 + 0.5, 0, 255).astype(np.uint8)
    if cfg.jpeg_quality is not None:
        ok, buf = cv2.imencode(".jpg", out[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(cfg.jpeg_quality)])
        if ok:
            dec = cv2.imdecode(buf, cv2.IMREAD_COLOR)
            assert dec is not None  # the JPEG encoded just above
            out = dec[:, :, ::-1].copy()
    return out


@dataclass
class SensorNoise:
    """Both noise models together."""

    depth: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    color: ColorNoiseConfig = field(default_factory=ColorNoiseConfig)
