"""Decoding of ROS image payloads (raw encodings, JPEG/PNG, compressedDepth)."""

from __future__ import annotations

import struct

import cv2
import numpy as np
import pytest

from lookaround_cli.errors import InputError
from lookaround_cli.io.image_codecs import (
    compressed_depth_format, decode_color, decode_depth, decode_depth_mm, encode_compressed_color, encode_compressed_depth,
    is_depth_encoding,
)
from lookaround_cli.io.messages import ImageMsg
from lookaround_cli.io.rosbag_writer import image_payload

RNG = np.random.default_rng(7)
H, W = 5, 6
RGB = RNG.integers(0, 256, (H, W, 3), dtype=np.uint8)
GREY = RNG.integers(0, 256, (H, W), dtype=np.uint8)
RGB16 = RNG.integers(0, 65536, (H, W, 3), dtype=np.uint16)
MM = RNG.integers(0, 65536, (H, W), dtype=np.uint16)


def raw_msg(array: np.ndarray, encoding: str, step: int | None = None, bigendian: bool = False,
            as_bytes: bool = False) -> ImageMsg:
    data, h, w, step = image_payload(array, encoding, step, bigendian)
    return ImageMsg("/t", 1, 1, "cam", False, encoding, data.tobytes() if as_bytes else data, w, h, step, bigendian)


def compressed_msg(data: bytes, fmt: str) -> ImageMsg:
    return ImageMsg("/t", 1, 1, "cam", True, fmt, data)


def scale16(a: np.ndarray) -> np.ndarray:
    return np.round(a.astype(np.float64) * 255.0 / 65535.0).astype(np.uint8)


COLOR_CASES = [
    ("rgb8", RGB, RGB), ("bgr8", RGB, RGB), ("rgba8", RGB, RGB), ("bgra8", RGB, RGB),
    ("mono8", GREY, np.repeat(GREY[:, :, None], 3, axis=2)),
    ("rgb16", RGB16, scale16(RGB16)), ("bgr16", RGB16, scale16(RGB16)),
    ("mono16", MM, np.repeat(scale16(MM)[:, :, None], 3, axis=2)),
]


@pytest.mark.parametrize("bigendian", [False, True])
@pytest.mark.parametrize("pad", [0, 7])
@pytest.mark.parametrize("encoding,array,expected", COLOR_CASES, ids=[c[0] for c in COLOR_CASES])
def test_raw_color_exact(encoding: str, array: np.ndarray, expected: np.ndarray, pad: int, bigendian: bool) -> None:
    row = image_payload(array, encoding)[3]
    msg = raw_msg(array, encoding, step=row + pad, bigendian=bigendian, as_bytes=pad == 7)
    out = decode_color(msg)
    assert out.dtype == np.uint8 and out.shape == (H, W, 3) and out.flags.writeable
    np.testing.assert_array_equal(out, expected)


@pytest.mark.parametrize("encoding", ["bayer_rggb8", "bayer_bggr8", "bayer_gbrg8", "bayer_grbg8"])
def test_bayer_patterns_give_the_right_colour(encoding: str) -> None:
    flat = np.empty((8, 10, 3), np.uint8)
    flat[:] = (200, 100, 50)
    out = decode_color(raw_msg(flat, encoding, step=13))
    assert out.shape == (8, 10, 3)
    np.testing.assert_array_equal(out[2:-2, 2:-2], flat[2:-2, 2:-2])


@pytest.mark.parametrize("bigendian", [False, True])
@pytest.mark.parametrize("pad", [0, 6])
@pytest.mark.parametrize("encoding", ["16UC1", "mono16"])
def test_raw_16bit_depth_is_millimetres(encoding: str, pad: int, bigendian: bool) -> None:
    msg = raw_msg(MM, encoding, step=W * 2 + pad, bigendian=bigendian)
    out = decode_depth(msg)
    assert out.dtype == np.float32 and out.shape == (H, W)
    np.testing.assert_array_equal(out, MM.astype(np.float32) * np.float32(1e-3))


@pytest.mark.parametrize("bigendian", [False, True])
@pytest.mark.parametrize("pad", [0, 6])
def test_depth_mm_fast_path_writes_the_same_png(pad: int, bigendian: bool) -> None:
    """16UC1 straight to the dataset PNG: the same bytes as through float metres, and it decodes back."""
    from lookaround_cli.io.dataset import encode_depth_png, encode_depth_png_mm

    mm = MM.copy()
    mm[0, :3] = (0, 1, 65535)
    msg = raw_msg(mm, "16UC1", step=W * 2 + pad, bigendian=bigendian)
    raw = decode_depth_mm(msg)
    np.testing.assert_array_equal(raw, mm)
    for level in (0, 1, 6):
        png = encode_depth_png_mm(raw, level)
        assert png == encode_depth_png(decode_depth(msg), level)
        back = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(back, mm)
    every = np.arange(2**16, dtype=np.uint16).reshape(256, 256)  # every value, both paths
    assert encode_depth_png_mm(every, 1) == encode_depth_png(every.astype(np.float32) * np.float32(1e-3), 1)
    assert decode_depth_mm(raw_msg(np.ones((H, W), np.float32), "32FC1")) is None
    assert decode_depth_mm(compressed_msg(b"", "16UC1; compressedDepth png")) is None


@pytest.mark.parametrize("bigendian", [False, True])
@pytest.mark.parametrize("pad", [0, 4])
def test_raw_32fc1_exact_and_invalid_to_zero(pad: int, bigendian: bool) -> None:
    d = RNG.uniform(0.2, 20.0, (H, W)).astype(np.float32)
    d[0, 0], d[0, 1], d[0, 2], d[0, 3], d[0, 4] = np.nan, np.inf, -np.inf, -1.0, 0.0
    out = decode_depth(raw_msg(d, "32FC1", step=W * 4 + pad, bigendian=bigendian))
    expected = d.copy()
    expected[0, :5] = 0
    np.testing.assert_array_equal(out, expected)


def test_truncated_raw_payload_names_topic_and_encoding() -> None:
    msg = raw_msg(RGB, "rgb8")
    msg.data = bytes(msg.data)[:-20]
    with pytest.raises(InputError, match=r"/t.*rgb8.*truncated"):
        decode_color(msg)


def test_wrong_kind_and_unknown_encodings_are_refused() -> None:
    with pytest.raises(InputError, match="depth image, not colour"):
        decode_color(raw_msg(MM, "16UC1"))
    with pytest.raises(InputError, match="colour image, not depth"):
        decode_depth(raw_msg(RGB, "rgb8"))
    odd = ImageMsg("/t", 1, 1, "cam", False, "yuv422", b"\0" * 60, 6, 5, 12)
    with pytest.raises(InputError, match="yuv422"):
        decode_color(odd)
    with pytest.raises(InputError, match="cannot be decoded"):
        decode_color(compressed_msg(b"not an image", "jpeg"))


def test_jpeg_and_png_colour() -> None:
    yy, xx = np.mgrid[0:32, 0:48]
    smooth = np.stack([xx * 5, yy * 7, 128 + 0 * xx], axis=2).astype(np.uint8)
    data, fmt = encode_compressed_color(smooth, "jpeg", 95)
    assert fmt == "rgb8; jpeg compressed bgr8"
    out = decode_color(compressed_msg(data, fmt))
    assert np.abs(out.astype(int) - smooth).mean() < 3
    data, fmt = encode_compressed_color(RGB, "png")
    np.testing.assert_array_equal(decode_color(compressed_msg(data, fmt)), RGB)
    np.testing.assert_array_equal(decode_color(compressed_msg(data, "png")), RGB)


def test_png_stored_in_rgb_order() -> None:
    # "compressed rgb8": the file's channels are already RGB (cv2 would call them BGR).
    ok, buf = cv2.imencode(".png", RGB)
    assert ok
    np.testing.assert_array_equal(decode_color(compressed_msg(buf.tobytes(), "rgb8; png compressed rgb8")), RGB)


def test_compressed_depth_16uc1_exact() -> None:
    mm = RNG.integers(0, 10000, (H, W)).astype(np.uint16)
    data = encode_compressed_depth(mm.astype(np.float32) / 1000.0, "16UC1")
    assert struct.unpack("<iff", data[:12]) == (0, 0.0, 0.0) and data[12:20] == b"\x89PNG\r\n\x1a\n"
    for fmt in (compressed_depth_format("16UC1"), "16UC1; compressedDepth"):
        np.testing.assert_array_equal(decode_depth(compressed_msg(data, fmt)), mm.astype(np.float32) * np.float32(1e-3))
    # Beyond depth_max (10 m) the ROS codec writes 0.
    far = encode_compressed_depth(np.full((2, 2), 12.0, np.float32), "16UC1")
    assert not decode_depth(compressed_msg(far, "16UC1; compressedDepth png")).any()


def test_compressed_depth_32fc1_within_quantisation() -> None:
    d = RNG.uniform(0.2, 9.9, (H, W)).astype(np.float32)
    d[0, 0], d[0, 1], d[0, 2] = np.nan, 0.0, 11.0
    data = encode_compressed_depth(d, "32FC1")
    fmt, quant_a, quant_b = struct.unpack("<iff", data[:12])
    assert (fmt, quant_a, quant_b) == (0, 100 * 101, 1 - 100 * 101 / 10.0)
    out = decode_depth(compressed_msg(data, "32FC1; compressedDepth png"))
    assert out.dtype == np.float32 and (out[0, :3] == 0).all()
    valid = np.isfinite(d) & (d > 0) & (d < 10)
    err = np.abs(out - np.nan_to_num(d))[valid]
    # One inverse-depth step is d^2 / depthQuantA.
    assert (err <= (d[valid] ** 2) / quant_a * 1.01 + 1e-6).all()


def test_depth_png_and_headerless_compressed_depth() -> None:
    ok, buf = cv2.imencode(".png", MM)
    assert ok
    expected = MM.astype(np.float32) * np.float32(1e-3)
    for fmt in ("png", "16UC1; png", "16UC1; compressedDepth"):
        np.testing.assert_array_equal(decode_depth(compressed_msg(buf.tobytes(), fmt)), expected)
    ok, buf8 = cv2.imencode(".png", GREY)
    with pytest.raises(InputError, match="16-bit"):
        decode_depth(compressed_msg(buf8.tobytes(), "png"))
    with pytest.raises(InputError, match="JPEG"):
        decode_depth(compressed_msg(b"\xff\xd8", "jpeg"))


def test_rvl_is_refused_with_a_fix() -> None:
    rvl = struct.pack("<iff", 0, 0, 0) + struct.pack("<II", W, H) + b"\x01\x02\x03\x04"
    with pytest.raises(InputError, match=r"/t.*RVL compressedDepth is not supported.*format:=png"):
        decode_depth(compressed_msg(rvl, "16UC1; compressedDepth rvl"))
    rvl_enum = struct.pack("<iff", 1, 0, 0) + b"\x05\x00\x00\x00" * 4
    with pytest.raises(InputError, match="RVL"):
        decode_depth(compressed_msg(rvl_enum, "16UC1; compressedDepth"))
    with pytest.raises(InputError, match="compressed depth image, not colour"):
        decode_color(compressed_msg(rvl, "16UC1; compressedDepth rvl"))


@pytest.mark.parametrize("encoding,expected", [
    ("16UC1", True), ("mono16", True), ("32FC1", True), ("16UC1; compressedDepth png", True),
    ("32FC1; compressedDepth rvl", True), ("16UC1; png", True),
    ("rgb8", False), ("bgra8", False), ("mono8", False), ("bayer_rggb8", False), ("jpeg", False),
    ("rgb8; jpeg compressed bgr8", False), ("png", None), ("yuv422_weird", None),
])
def test_is_depth_encoding(encoding: str, expected: bool | None) -> None:
    assert is_depth_encoding(encoding) is expected
