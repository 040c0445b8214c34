"""Depth images of folder inputs: reading and decoding them to metres."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.io.dataset import DEPTH_SCALE_MM
from lookaround_cli.io.folder.options import FolderOptions


def decode_depth(raw: np.ndarray, encoding: str = "scaled", scale: float = DEPTH_SCALE_MM,
                 float_is_metres: bool = True) -> np.ndarray:
    """Decode a raw depth image into metres.

    Args:
        raw: (H, W) image as read by OpenCV (uint16, or float for metric depth).
        encoding: ``scaled`` (value / scale), ``nyu-disparity`` (raw Kinect disparity, byte
            swapped, metres = 351.3 / (1092.5 - d), invalid when d >= 1092) or ``sun-rotated``
            (mm = ((v >> 3) | (v << 13)) & 0xFFFF, then / scale).
        scale: units per metre for ``scaled`` and ``sun-rotated``.
        float_is_metres: take float images as metres, ignoring ``scale``.

    Returns:
        (H, W) float32 metres, 0 = invalid.
    """
    if encoding == "nyu-disparity":
        d = raw.astype(np.uint16).byteswap().astype(np.float32)
        with np.errstate(divide="ignore"):
            m = np.float32(351.3) / (np.float32(1092.5) - d)
        return np.where(d < 1092, m, 0).astype(np.float32)
    if encoding == "sun-rotated":
        v = raw.astype(np.uint32)
        mm = ((v >> 3) | (v << 13)) & 0xFFFF
        return (mm.astype(np.float32) / np.float32(scale)).astype(np.float32)
    if np.issubdtype(raw.dtype, np.floating):
        d = raw.astype(np.float32) if float_is_metres else raw.astype(np.float32) / np.float32(scale)
        return np.where(np.isfinite(d) & (d > 0), d, 0).astype(np.float32)
    return raw.astype(np.float32) / np.float32(scale)


def read_depth_file(path: Path, opts: FolderOptions, scale: float) -> np.ndarray:
    """Read and decode one depth image to (H, W) float32 metres (0 = invalid).

    Raises:
        InputError: if unreadable or not single-channel.
    """
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise InputError(f"{path}: cannot read depth image")
    if raw.ndim != 2:
        raise InputError(f"{path}: depth must be a single-channel image, got shape {raw.shape}; pass the right folder.depth_dir")
    if raw.dtype == np.uint8:
        raise InputError(f"{path}: depth is 8-bit (a visualisation?); metric 16-bit or float depth is needed")
    return decode_depth(raw, opts.depth_encoding, scale, float_is_metres=opts.depth_scale is None)
