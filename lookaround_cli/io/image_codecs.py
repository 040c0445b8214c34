"""Decoding (and, for tests and recorders, encoding) of ROS image payloads.

Input is a normalised :class:`~lookaround_cli.io.messages.ImageMsg`: a raw ``sensor_msgs/Image``
(``encoding``, ``step``, ``is_bigendian``) or a ``sensor_msgs/CompressedImage`` (``format``).

Outputs follow the in-memory conventions of DESIGN.md:

- colour: (H, W, 3) uint8 RGB;
- depth: (H, W) float32 metres, **0 = invalid** (NaN, inf, negative and "no return" all map to 0).

Compressed depth follows ROS ``compressed_depth_image_transport``: the payload is a 12-byte
``ConfigHeader`` (int32 ``compressionFormat``, float32 ``depthQuantA``, float32 ``depthQuantB``)
followed by a PNG. ``16UC1`` PNGs hold millimetres; ``32FC1`` PNGs hold quantised inverse depth,
``depth = depthQuantA / (value - depthQuantB)`` for ``value != 0``. The RVL variant is refused.
"""

from __future__ import annotations

import struct
from typing import Literal

import cv2
import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.io.messages import ImageMsg

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
CONFIG_HEADER = struct.Struct("<iff")  # compressionFormat, depthQuantA, depthQuantB
INV_DEPTH = 0  # compressionFormat value written by compressed_depth_image_transport

# Defaults of compressed_depth_image_transport (parameters depth_max, depth_quantization).
DEFAULT_DEPTH_MAX_M = 10.0
DEFAULT_DEPTH_QUANTIZATION = 100.0

# Raw colour encodings: (numpy dtype, channels).
_COLOR_LAYOUT: dict[str, tuple[str, int]] = {
    "rgb8": ("u1", 3), "bgr8": ("u1", 3), "rgba8": ("u1", 4), "bgra8": ("u1", 4),
    "mono8": ("u1", 1), "8uc1": ("u1", 1), "8uc3": ("u1", 3), "8uc4": ("u1", 4),
    "rgb16": ("u2", 3), "bgr16": ("u2", 3), "rgba16": ("u2", 4), "bgra16": ("u2", 4),
    "mono16": ("u2", 1),
    "bayer_rggb8": ("u1", 1), "bayer_bggr8": ("u1", 1), "bayer_gbrg8": ("u1", 1), "bayer_grbg8": ("u1", 1),
}
# ROS Bayer patterns -> OpenCV codes (OpenCV names the pattern by the second row, as cv_bridge does).
_BAYER_TO_RGB = {
    "bayer_rggb8": cv2.COLOR_BayerBG2RGB, "bayer_bggr8": cv2.COLOR_BayerRG2RGB,
    "bayer_gbrg8": cv2.COLOR_BayerGR2RGB, "bayer_grbg8": cv2.COLOR_BayerGB2RGB,
}
# Channel order of colour encodings, as indices into the stored channels giving R, G, B.
_BGR_LIKE = {"bgr8", "bgra8", "bgr16", "bgra16", "8uc3", "8uc4"}  # cv_bridge treats 8UC3 as BGR

# Raw depth encodings: (numpy dtype, metres per unit).
_DEPTH_LAYOUT: dict[str, tuple[str, float]] = {
    "16uc1": ("u2", 1e-3), "mono16": ("u2", 1e-3), "32fc1": ("f4", 1.0), "64fc1": ("f8", 1.0),
}

_REPUBLISH_HINT = ("republish the depth with compressed_depth_image_transport parameter format:=png "
                   "(or record the raw image topic)")


def _fail(msg: ImageMsg, what: str, todo: str) -> InputError:
    kind = "format" if msg.compressed else "encoding"
    return InputError(f"topic {msg.topic}: {kind} {msg.encoding!r}: {what}; {todo}")


def _payload(msg: ImageMsg) -> bytes | memoryview:
    """The message payload as a bytes-like object (no copy for numpy arrays)."""
    data = msg.data
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data).reshape(-1).view(np.uint8).data
    return data


def _as_uint8(msg: ImageMsg) -> np.ndarray:
    data = msg.data
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data).reshape(-1).view(np.uint8)
    return np.frombuffer(data, dtype=np.uint8)


def _raw_pixels(msg: ImageMsg, dtype: str, channels: int) -> np.ndarray:
    """View a raw image payload as (H, W, C) of ``dtype`` in native byte order.

    Honours the row stride ``step`` (row padding) and ``is_bigendian``.

    Raises:
        InputError: if the payload is shorter than ``step * height`` or the step is too small.
    """
    h, w = int(msg.height), int(msg.width)
    item = np.dtype(dtype).itemsize
    row_bytes = w * channels * item
    step = int(msg.step) or row_bytes
    if h <= 0 or w <= 0:
        raise _fail(msg, f"invalid image size {w}x{h}", "check the recording")
    if step < row_bytes:
        raise _fail(msg, f"step {step} is smaller than width*bytes_per_pixel = {row_bytes}",
                    "the message is malformed; check the camera driver")
    buf = _as_uint8(msg)
    # ROS requires len(data) == step * height; accept a last row without its padding.
    need = step * (h - 1) + row_bytes
    if buf.size < need:
        raise _fail(msg, f"payload has {buf.size} bytes, {w}x{h} needs {need} (step {step})",
                    "the message is truncated; check the recording")
    if buf.size < step * h:
        buf = np.concatenate([buf[:need], np.zeros(step * h - need, np.uint8)])
    rows = buf[: step * h].reshape(h, step)[:, :row_bytes]
    order: Literal[">", "<"] = ">" if msg.is_bigendian and item > 1 else "<"
    arr = np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(order))
    return arr.reshape(h, w, channels).astype(np.dtype(dtype).newbyteorder("="), copy=False)


def _owned(arr: np.ndarray) -> np.ndarray:
    """``arr`` itself when it is writable, else a copy (never hand out a view of a message buffer)."""
    return arr if arr.flags.writeable and arr.flags.c_contiguous else np.array(arr, order="C")


def _to_uint8(arr: np.ndarray) -> np.ndarray:
    """Scale uint16 to uint8 (full range to full range, rounded); pass uint8 through."""
    if arr.dtype == np.uint8:
        return arr
    return ((arr.astype(np.uint32) * 255 + 32767) // 65535).astype(np.uint8)


def _rgb_from_channels(arr: np.ndarray, bgr_order: bool) -> np.ndarray:
    """(H, W, C) with C in {1, 3, 4} and uint8/uint16 -> (H, W, 3) uint8 RGB (alpha dropped)."""
    arr = _to_uint8(arr)
    c = arr.shape[2]
    if c == 1:
        out = np.repeat(arr, 3, axis=2)
    elif bgr_order:
        out = arr[..., 2::-1]
    else:
        out = arr[..., :3]
    return _owned(out)


def _compressed_kind(fmt: str) -> str:
    """``"depth"`` for compressedDepth payloads, else ``"image"``."""
    return "depth" if "compresseddepth" in fmt.lower().replace(" ", "") else "image"


def _imdecode(msg: ImageMsg, data: bytes | memoryview) -> np.ndarray:
    arr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise _fail(msg, "the payload cannot be decoded as JPEG/PNG", "the message is corrupt or uses an unsupported codec")
    return arr


def decode_color(msg: ImageMsg) -> np.ndarray:
    """Decode a colour (or grey) image message.

    Args:
        msg: raw (``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``, ``mono8``, ``mono16``, ``rgb16``,
            ``bgr16``, ``bayer_*8``, ``8UC1/3/4``) or compressed (``jpeg``, ``png``,
            ``rgb8; jpeg compressed bgr8``...) image.

    Returns:
        (H, W, 3) uint8 RGB; grey images are replicated to 3 channels, 16-bit data is scaled to
        8 bits (65535 -> 255), alpha is dropped.

    Raises:
        InputError: for depth or unknown encodings and undecodable payloads.
    """
    if msg.compressed:
        if _compressed_kind(msg.encoding) == "depth":
            raise _fail(msg, "this is a compressed depth image, not colour", "choose a colour image topic")
        arr = _imdecode(msg, _payload(msg))
        if arr.ndim == 2:
            arr = arr[:, :, None]
        # cv2.imdecode returns the channels as stored; image_transport stores BGR unless the
        # format says "compressed rgb..." (see compressed_image_transport's subscriber).
        stored_rgb = "compressed rgb" in msg.encoding.lower()
        return _rgb_from_channels(arr, bgr_order=not stored_rgb)
    enc = msg.encoding.lower()
    if enc in _BAYER_TO_RGB:
        mosaic = _raw_pixels(msg, "u1", 1)[:, :, 0]
        return cv2.cvtColor(np.ascontiguousarray(mosaic), _BAYER_TO_RGB[enc])
    layout = _COLOR_LAYOUT.get(enc)
    if layout is None:
        if enc in _DEPTH_LAYOUT:
            raise _fail(msg, "this is a depth image, not colour", "choose a colour image topic")
        raise _fail(msg, "unsupported colour encoding",
                    f"supported: {', '.join(sorted(_COLOR_LAYOUT))}; convert the topic (e.g. image_proc) and re-record")
    return _rgb_from_channels(_raw_pixels(msg, *layout), bgr_order=enc in _BGR_LIKE)


def _clean_depth(depth: np.ndarray) -> np.ndarray:
    """float -> float32 metres with NaN/inf/negative mapped to 0."""
    d = depth.astype(np.float32, copy=False)
    bad = ~np.isfinite(d) | (d < 0)
    if bad.any():
        return np.where(bad, np.float32(0), d)
    return _owned(d)


def _split_compressed_depth(msg: ImageMsg, data: bytes | memoryview) -> tuple[tuple[int, float, float] | None, bytes | memoryview]:
    """Split a compressedDepth payload into (ConfigHeader or None, PNG bytes).

    Raises:
        InputError: for RVL payloads and payloads that hold no PNG.
    """
    fmt = msg.encoding.lower()
    if "rvl" in fmt:
        raise _fail(msg, "RVL compressedDepth is not supported", _REPUBLISH_HINT)
    head = bytes(data[:20])
    if head[:8] == PNG_MAGIC:  # older publishers: a bare PNG, no ConfigHeader
        return None, data
    if len(data) > CONFIG_HEADER.size and head[12:20] == PNG_MAGIC:
        return CONFIG_HEADER.unpack(head[:12]), data[CONFIG_HEADER.size:]
    if len(data) >= CONFIG_HEADER.size and CONFIG_HEADER.unpack(head[:12])[0] == 1:
        raise _fail(msg, "RVL compressedDepth is not supported", _REPUBLISH_HINT)
    raise _fail(msg, "compressedDepth payload holds no PNG image (an RVL payload without 'rvl' in the format?)",
                _REPUBLISH_HINT)


def _decode_png16(msg: ImageMsg, data: bytes | memoryview) -> np.ndarray:
    arr = _imdecode(msg, data)
    if arr.ndim != 2 or arr.dtype != np.uint16:
        raise _fail(msg, f"expected a single-channel 16-bit PNG, got {arr.dtype} with shape {arr.shape}",
                    "record depth as 16UC1 (mm) or 32FC1 (m), raw or with compressed_depth_image_transport")
    return arr


def _decode_compressed_depth(msg: ImageMsg) -> np.ndarray:
    data = _payload(msg)
    fmt = msg.encoding
    if _compressed_kind(fmt) == "depth":
        header, png = _split_compressed_depth(msg, data)
        values = _decode_png16(msg, png)
        base = fmt.split(";", 1)[0].strip().lower() if ";" in fmt else ""
        if base.startswith("32f") or base.startswith("64f"):
            if header is None:
                raise _fail(msg, "32-bit compressedDepth without the quantisation header",
                            "cannot recover depth; record the raw depth topic or a 16UC1 compressedDepth")
            _, quant_a, quant_b = header
            v = values.astype(np.float32)
            with np.errstate(divide="ignore", invalid="ignore"):
                depth = np.float32(quant_a) / (v - np.float32(quant_b))
            return _clean_depth(np.where(values == 0, np.float32(0), depth))
        return values.astype(np.float32) * np.float32(1e-3)
    head = fmt.split(";", 1)[0].strip().lower()
    if head in ("jpeg", "jpg") or "jpeg" in fmt.lower():
        raise _fail(msg, "JPEG cannot hold depth", "record depth raw, as 16-bit PNG, or with compressed_depth_image_transport")
    if head not in ("png", "16uc1", "mono16", ""):
        raise _fail(msg, "unsupported compressed depth format",
                    "use 16-bit PNG in millimetres or compressed_depth_image_transport (png)")
    return _decode_png16(msg, data).astype(np.float32) * np.float32(1e-3)


def decode_depth(msg: ImageMsg) -> np.ndarray:
    """Decode a depth image message.

    Args:
        msg: raw ``16UC1``/``mono16`` (mm) or ``32FC1``/``64FC1`` (m), or compressed: 16-bit
            ``png`` (mm), ``16UC1; compressedDepth[ png]`` (mm), ``32FC1; compressedDepth[ png]``
            (quantised inverse depth).

    Returns:
        (H, W) float32 depth in metres, 0 = invalid.

    Raises:
        InputError: for colour/unknown encodings, RVL compressedDepth and undecodable payloads.
    """
    if msg.compressed:
        return _decode_compressed_depth(msg)
    enc = msg.encoding.lower()
    layout = _DEPTH_LAYOUT.get(enc)
    if layout is None:
        if enc in _COLOR_LAYOUT:
            raise _fail(msg, "this is a colour image, not depth", "choose a depth image topic")
        raise _fail(msg, "unsupported depth encoding", "record depth as 16UC1 (mm) or 32FC1 (m)")
    dtype, scale = layout
    raw = _raw_pixels(msg, dtype, 1)[:, :, 0]
    if dtype == "u2":
        return raw.astype(np.float32) * np.float32(scale)
    return _clean_depth(raw)


def decode_depth_mm(msg: ImageMsg) -> np.ndarray | None:
    """The (H, W) uint16 millimetres of a raw ``16UC1`` / ``mono16`` depth message, else None.

    :func:`decode_depth` gives these values times 1e-3 (float32 metres); ingest writes the
    dataset's millimetre PNG straight from them (``encode_depth_png_mm``), without the round trip.
    """
    if msg.compressed:
        return None
    layout = _DEPTH_LAYOUT.get(msg.encoding.lower())
    if layout is None or layout[0] != "u2":
        return None
    return _raw_pixels(msg, "u2", 1)[:, :, 0]


def is_depth_encoding(encoding: str) -> bool | None:
    """Whether an image encoding or compressed format string denotes depth.

    Args:
        encoding: a raw encoding (``16UC1``, ``rgb8``...) or a CompressedImage ``format``.

    Returns:
        True for ``16UC1``/``mono16``/``32FC1``/``64FC1`` and compressedDepth formats, False for
        colour encodings and JPEG, None when it cannot be told (a plain ``png``, unknown names).
    """
    enc = (encoding or "").strip().lower()
    if _compressed_kind(enc) == "depth":
        return True
    head = enc.split(";", 1)[0].strip()
    if head in _DEPTH_LAYOUT or head in ("16sc1",):
        return True
    if head in _COLOR_LAYOUT or head in ("jpeg", "jpg"):
        return False
    return None


def compressed_depth_format(encoding: str = "16UC1") -> str:
    """The CompressedImage ``format`` string ROS writes for a PNG compressedDepth of ``encoding``."""
    return f"{encoding}; compressedDepth png"


def encode_compressed_depth(depth_m: np.ndarray, fmt: str = "16UC1", depth_max: float = DEFAULT_DEPTH_MAX_M,
                            depth_quantization: float = DEFAULT_DEPTH_QUANTIZATION, png_level: int = 1) -> bytes:
    """Encode depth as a ``compressed_depth_image_transport`` PNG payload (header + PNG).

    Mirrors the ROS codec: ``16UC1`` stores rounded millimetres and zeroes values beyond
    ``depth_max``; ``32FC1`` stores ``uint16(depthQuantA / d + depthQuantB)`` with
    ``depthQuantA = q * (q + 1)``, ``depthQuantB = 1 - depthQuantA / depth_max``, 0 for invalid
    or ``d >= depth_max`` (and, unlike ROS, which would wrap around, for depths so small that the
    value overflows 16 bits). Pair it with :func:`compressed_depth_format` for the ``format``.

    Args:
        depth_m: (H, W) float depth in metres; 0/NaN/inf/negative = invalid.
        fmt: ``"16UC1"`` or ``"32FC1"``: the encoding of the original raw image.
        depth_max: maximum depth kept (m).
        depth_quantization: the ``depth_quantization`` parameter (32FC1 only).
        png_level: PNG compression level 0-9.

    Returns:
        The CompressedImage ``data`` bytes.
    """
    d = np.asarray(depth_m, dtype=np.float32)
    valid = np.isfinite(d) & (d > 0)
    if fmt.upper() == "16UC1":
        mm = np.rint(np.where(valid, d, 0).astype(np.float64) * 1000.0)
        mm[(mm > np.floor(depth_max * 1000.0)) | (mm > 65535)] = 0
        header = CONFIG_HEADER.pack(INV_DEPTH, 0.0, 0.0)
        values = mm.astype(np.uint16)
    elif fmt.upper() == "32FC1":
        quant_a = np.float32(depth_quantization * (depth_quantization + 1.0))
        quant_b = np.float32(1.0 - quant_a / np.float32(depth_max))
        valid &= d < np.float32(depth_max)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(valid, quant_a / np.where(valid, d, 1) + quant_b, 0).astype(np.float32)
        inv[inv >= 65536] = 0
        values = np.floor(inv).astype(np.uint16)  # the C++ cast truncates
        header = CONFIG_HEADER.pack(INV_DEPTH, float(quant_a), float(quant_b))
    else:
        raise ValueError(f"fmt must be 16UC1 or 32FC1, got {fmt!r}")
    ok, buf = cv2.imencode(".png", values, [cv2.IMWRITE_PNG_COMPRESSION, int(png_level)])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return header + buf.tobytes()


def encode_compressed_color(rgb: np.ndarray, codec: str = "jpeg", quality: int = 95) -> tuple[bytes, str]:
    """Encode (H, W, 3) uint8 RGB the way ``compressed_image_transport`` does.

    Args:
        rgb: (H, W, 3) uint8 RGB.
        codec: ``"jpeg"`` or ``"png"``.
        quality: JPEG quality 0-100.

    Returns:
        ``(data, format)`` for a CompressedImage, e.g. ``(b"...", "rgb8; jpeg compressed bgr8")``.
    """
    codec = codec.lower()
    if codec not in ("jpeg", "png"):
        raise ValueError(f"codec must be jpeg or png, got {codec!r}")
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if codec == "jpeg" else [cv2.IMWRITE_PNG_COMPRESSION, 1]
    ok, buf = cv2.imencode(".jpg" if codec == "jpeg" else ".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), params)
    if not ok:
        raise RuntimeError(f"{codec} encoding failed")
    return buf.tobytes(), f"rgb8; {codec} compressed bgr8"
