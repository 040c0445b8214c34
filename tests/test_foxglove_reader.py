"""Round trips through Foxglove-schema MCAP files (protobuf and JSON) and the reader's errors."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.writer import CompressionType

import foxglove_factory as ff
from lookaround_cli.errors import InputError
from lookaround_cli.geometry.se3 import from_quat_trans
from lookaround_cli.io.foxglove_reader import FoxgloveMcapReader, is_mcap_file, is_static_topic, mcap_profile
from lookaround_cli.io.messages import (
    KIND_CAMERA_INFO,
    KIND_COMPRESSED,
    KIND_IMAGE,
    KIND_OTHER,
    KIND_POSE,
    KIND_TF,
    KIND_TF_STATIC,
    CameraInfoMsg,
    ImageMsg,
    PoseMsg,
    TransformMsg,
)

ENCODINGS = ["protobuf", "json"]
S = 1_000_000_000  # ns per second

# encoding -> (dtype, channels)
RAW_FORMATS = {"rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "mono8": (np.uint8, 1),
               "16UC1": (np.uint16, 1), "32FC1": (np.float32, 1)}


def _padded_image(encoding: str, width: int = 5, height: int = 3, pad: int = 3) -> tuple[bytes, int, np.ndarray]:
    """Pixels with ``pad`` junk bytes after each row: (payload, step, pixel array)."""
    dtype, ch = RAW_FORMATS[encoding]
    rng = np.random.default_rng(len(encoding))
    pixels = (rng.random((height, width, ch)) * 1000).astype(dtype)
    row_bytes = width * ch * np.dtype(dtype).itemsize
    step = row_bytes + pad
    buf = np.full((height, step), 0xAB, np.uint8)
    buf[:, :row_bytes] = pixels.reshape(height, -1).view(np.uint8)
    return buf.tobytes(), step, pixels


def _write(tmp_path: Path, encoding: str, records: list[ff.Record], profile: str = "") -> Path:
    path = tmp_path / f"log_{encoding}.mcap"
    ff.write_mcap(path, records, encoding, profile=profile)
    return path


def _read_all(path: Path) -> list:
    with FoxgloveMcapReader(path) as r:
        return list(r.read([t.name for t in r.topics()]))


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_raw_images_with_row_padding(tmp_path: Path, encoding: str) -> None:
    records, expected = [], {}
    for i, enc in enumerate(RAW_FORMATS):
        data, step, _ = _padded_image(enc)
        topic = f"/cam/{enc}"
        records.append((topic, "foxglove.RawImage", 10 * S + i, ff.raw_image(5 * S + 123 + i, "cam_optical", 5, 3, enc, step, data)))
        expected[topic] = (enc, step, data, 5 * S + 123 + i, 10 * S + i)
    msgs = _read_all(_write(tmp_path, encoding, records))
    assert len(msgs) == len(RAW_FORMATS)
    for m in msgs:
        enc, step, data, stamp, log = expected[m.topic]
        assert isinstance(m, ImageMsg) and not m.compressed and not m.is_bigendian
        assert (m.encoding, m.width, m.height, m.step, m.frame_id) == (enc, 5, 3, step, "cam_optical")
        assert bytes(m.data) == data
        assert (m.stamp_ns, m.log_ns) == (stamp, log)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_compressed_images_payload_exact(tmp_path: Path, encoding: str) -> None:
    img = np.random.default_rng(0).integers(0, 255, (8, 10, 3), dtype=np.uint8)
    jpeg = cv2.imencode(".jpg", img)[1].tobytes()
    png = cv2.imencode(".png", img)[1].tobytes()
    records = [("/cam/jpeg", "foxglove.CompressedImage", 2 * S, ff.compressed_image(S, "cam", "jpeg", jpeg)),
               ("/cam/png", "foxglove.CompressedImage", 3 * S, ff.compressed_image(S + 1, "cam", "png", png))]
    jm, pm = _read_all(_write(tmp_path, encoding, records))
    assert jm.compressed and pm.compressed
    assert (jm.encoding, bytes(jm.data), jm.stamp_ns, jm.width, jm.height) == ("jpeg", jpeg, S, 0, 0)
    assert (pm.encoding, bytes(pm.data), pm.stamp_ns) == ("png", png, S + 1)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_calibration(tmp_path: Path, encoding: str) -> None:
    K = [525.5, 0.0, 319.25, 0.0, 524.75, 239.5, 0.0, 0.0, 1.0]
    D = [0.1, -0.2, 0.001, 0.002, 0.03]
    records = [("/cam/calibration", "foxglove.CameraCalibration", 7 * S, ff.calibration(6 * S, "cam", 640, 480, K, D))]
    (m,) = _read_all(_write(tmp_path, encoding, records))
    assert isinstance(m, CameraInfoMsg)
    assert (m.K, m.D, m.width, m.height, m.distortion_model) == (K, D, 640, 480, "plumb_bob")
    assert (m.stamp_ns, m.log_ns, m.frame_id, m.topic) == (6 * S, 7 * S, "cam", "/cam/calibration")


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_transforms_and_poses(tmp_path: Path, encoding: str) -> None:
    q1 = np.array([0.1, 0.2, 0.3, 0.9]) / np.linalg.norm([0.1, 0.2, 0.3, 0.9])
    q2 = [0.0, 0.0, np.sin(0.3), np.cos(0.3)]
    records = [
        ("/tf", "foxglove.FrameTransform", 3 * S, ff.frame_transform(3 * S - 7, "odom", "base_link", [1, 2, 3], q1)),
        ("/tf_static", "foxglove.FrameTransforms", 1 * S, ff.frame_transforms([
            ff.frame_transform(11, "base_link", "camera", [0.1, 0, 0.5], q2),
            ff.frame_transform(12, "camera", "camera_optical", [0, 0, 0], [-0.5, 0.5, -0.5, 0.5])])),
        ("/pose", "foxglove.PoseInFrame", 2 * S, ff.pose_in_frame(2 * S - 5, "map", [4, 5, 6], q2)),
    ]
    msgs = _read_all(_write(tmp_path, encoding, records))
    assert [m.log_ns for m in msgs] == [1 * S, 1 * S, 2 * S, 3 * S]  # log-time order, not write order
    s1, s2, pose, tf = msgs
    assert isinstance(s1, TransformMsg) and s1.static and s2.static and not tf.static
    assert (s1.parent, s1.child, s1.stamp_ns, s1.topic) == ("base_link", "camera", 11, "/tf_static")
    assert (s2.parent, s2.child, s2.stamp_ns) == ("camera", "camera_optical", 12)
    np.testing.assert_allclose(s1.T, from_quat_trans(q2, [0.1, 0, 0.5]), atol=1e-12)
    np.testing.assert_allclose(s2.T, from_quat_trans([-0.5, 0.5, -0.5, 0.5], [0, 0, 0]), atol=1e-12)
    assert (tf.parent, tf.child, tf.stamp_ns, tf.log_ns) == ("odom", "base_link", 3 * S - 7, 3 * S)
    np.testing.assert_allclose(tf.T, from_quat_trans(q1, [1, 2, 3]), atol=1e-12)
    assert isinstance(pose, PoseMsg) and pose.child_frame_id is None
    assert (pose.frame_id, pose.stamp_ns, pose.topic) == ("map", 2 * S - 5, "/pose")
    np.testing.assert_allclose(pose.T, from_quat_trans(q2, [4, 5, 6]), atol=1e-12)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_zero_timestamp_falls_back_to_log_time_and_missing_rotation_is_identity(tmp_path: Path, encoding: str) -> None:
    spec = ff.frame_transform(0, "a", "b", [1, 0, 0], [0, 0, 0, 1])
    del spec["timestamp"], spec["rotation"]
    (m,) = _read_all(_write(tmp_path, encoding, [("/tf", "foxglove.FrameTransform", 42, spec)]))
    assert m.stamp_ns == 42 and m.log_ns == 42
    np.testing.assert_allclose(m.T, from_quat_trans([0, 0, 0, 1], [1, 0, 0]))


def _mixed_records() -> list[ff.Record]:
    data, step, _ = _padded_image("16UC1")
    recs: list[ff.Record] = []
    for i in range(3):
        recs.append(("/depth", "foxglove.RawImage", 100 + 10 * i, ff.raw_image(90 + 10 * i, "cam", 5, 3, "16UC1", step, data)))
        recs.append(("/color", "foxglove.CompressedImage", 101 + 10 * i, ff.compressed_image(91 + 10 * i, "cam_c", "jpeg", b"\xff\xd8")))
    recs.append(("/calib", "foxglove.CameraCalibration", 105, ff.calibration(0, "cam", 5, 3, [1, 0, 2, 0, 1, 1, 0, 0, 1], [])))
    recs.append(("/tf_static", "foxglove.FrameTransform", 50, ff.frame_transform(0, "a", "b", [0, 0, 0], [0, 0, 0, 1])))
    recs.append(("/tf", "foxglove.FrameTransforms", 99, ff.frame_transforms([])))
    recs.append(("/path", "foxglove.PosesInFrame", 120, {"timestamp": 120, "frame_id": "map", "poses": []}))
    return recs


def _check_topics(r: FoxgloveMcapReader) -> None:
    t = {i.name: i for i in r.topics()}
    assert set(t) == {"/depth", "/color", "/calib", "/tf_static", "/tf", "/path"}
    assert (t["/depth"].kind, t["/depth"].count, t["/depth"].start_ns, t["/depth"].end_ns) == (KIND_IMAGE, 3, 100, 120)
    assert (t["/depth"].encoding, t["/depth"].frame_id, t["/depth"].width, t["/depth"].height) == ("16UC1", "cam", 5, 3)
    assert t["/depth"].msgtype == "foxglove.RawImage"
    assert (t["/color"].kind, t["/color"].count, t["/color"].encoding, t["/color"].frame_id) == (KIND_COMPRESSED, 3, "jpeg", "cam_c")
    assert (t["/color"].start_ns, t["/color"].end_ns) == (101, 121)
    assert (t["/calib"].kind, t["/calib"].count, t["/calib"].width, t["/calib"].height) == (KIND_CAMERA_INFO, 1, 5, 3)
    assert (t["/tf_static"].kind, t["/tf"].kind, t["/path"].kind) == (KIND_TF_STATIC, KIND_TF, KIND_OTHER)
    assert t["/tf"].start_ns == t["/tf"].end_ns == 99


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_topics_from_summary(tmp_path: Path, encoding: str) -> None:
    with FoxgloveMcapReader(_write(tmp_path, encoding, _mixed_records())) as r:
        _check_topics(r)
        assert r.description == f"Foxglove MCAP ({'protobuf' if encoding == 'protobuf' else 'json'})"
        msgs = list(r.read(["/depth", "/color", "/path", "/tf"]))  # /path skipped, empty /tf yields nothing
    assert [m.log_ns for m in msgs] == [100, 101, 110, 111, 120, 121]


@pytest.mark.parametrize("options", [dict(use_statistics=False), dict(use_chunking=False),
                                     dict(use_chunking=False, use_statistics=False, repeat_channels=False,
                                          repeat_schemas=False)])
@pytest.mark.parametrize("in_order", [True, False])
def test_topics_and_order_without_statistics_or_index(tmp_path: Path, options: dict, in_order: bool) -> None:
    path = tmp_path / "plain.mcap"
    records = sorted(_mixed_records(), key=lambda r: r[2], reverse=not in_order)
    ff.write_json_mcap(path, records, **options)
    with FoxgloveMcapReader(path) as r:
        _check_topics(r)
        stamps = [m.log_ns for m in r.read(["/depth", "/color", "/calib", "/tf_static"])]
    assert stamps == sorted(stamps) and len(stamps) == 8


def test_static_rule() -> None:
    assert is_static_topic("/tf_static") and is_static_topic("/robot/Static_transforms")
    assert not is_static_topic("/tf") and not is_static_topic("/transforms")


def test_mcap_profile(tmp_path: Path) -> None:
    rec = [("/tf", "foxglove.FrameTransform", 1, ff.frame_transform(1, "a", "b", [0, 0, 0], [0, 0, 0, 1]))]
    ff.write_protobuf_mcap(tmp_path / "a.mcap", rec)
    ff.write_json_mcap(tmp_path / "b.mcap", rec, profile="foxglove")
    ff.write_raw_channel_mcap(tmp_path / "c.mcap", "/image", "sensor_msgs/msg/Image", "ros2msg", "cdr", [b"x"],
                              profile="ros2")
    assert [mcap_profile(tmp_path / n) for n in ("a.mcap", "b.mcap", "c.mcap")] == ["", "foxglove", "ros2"]
    assert is_mcap_file(tmp_path / "a.mcap") and not is_mcap_file(tmp_path / "missing.mcap")


def test_not_mcap_and_missing(tmp_path: Path) -> None:
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"#ROSBAG V2.0\n" + b"\0" * 64)
    for fn in (FoxgloveMcapReader, mcap_profile):
        with pytest.raises(InputError, match="not an MCAP file"):
            fn(bad)
        with pytest.raises(InputError, match="no such file"):
            fn(tmp_path / "missing.mcap")


def test_truncated_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "protobuf", _mixed_records())
    blob = path.read_bytes()
    path.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(InputError, match="truncated.*mcap recover"):
        FoxgloveMcapReader(path)


def test_corrupt_chunk_crc(tmp_path: Path) -> None:
    path = tmp_path / "crc.mcap"
    payload = b"A" * 300
    ff.write_json_mcap(path, [("/c", "foxglove.CompressedImage", 5, ff.compressed_image(5, "c", "jpeg", payload))],
                       compression=CompressionType.NONE)
    blob = bytearray(path.read_bytes())
    i = blob.index(b"QUFBQUFB")  # inside the base64 payload, in an uncompressed chunk
    blob[i] = ord("B")
    path.write_bytes(bytes(blob))
    with pytest.raises(InputError, match="damaged.*mcap recover"):
        _read_all(path)


def test_unsupported_encoding_and_unknown_topic(tmp_path: Path) -> None:
    path = tmp_path / "fb.mcap"
    ff.write_raw_channel_mcap(path, "/image", "foxglove.RawImage", "flatbuffer", "flatbuffer", [b"\0" * 8])
    with FoxgloveMcapReader(path) as r:
        (t,) = r.topics()
        assert (t.name, t.kind, t.count, t.encoding) == ("/image", KIND_IMAGE, 1, None)  # listed, not peeked
        with pytest.raises(InputError, match="/image.*'flatbuffer'.*unsupported"):
            r.read(["/image"])
        with pytest.raises(InputError, match="no channel named /nope"):
            r.read(["/nope"])


def test_undecodable_message(tmp_path: Path) -> None:
    path = tmp_path / "badjson.mcap"
    ff.write_raw_channel_mcap(path, "/tf", "foxglove.FrameTransform", "jsonschema", "json", [b"{not json"])
    with FoxgloveMcapReader(path) as r:
        with pytest.raises(InputError, match="/tf.*not a valid foxglove.FrameTransform"):
            list(r.read(["/tf"]))


def test_pose_kind_and_odometry(tmp_path: Path) -> None:
    odom = {"timestamp": 7, "frame_id": "odom", "body_frame_id": "base_link",
            "pose": {"position": {"x": 1.0}, "orientation": {"w": 1.0}}}
    records = [("/odom", "foxglove.Odometry", 8, odom),
               ("/pose", "foxglove.PoseInFrame", 9, ff.pose_in_frame(9, "map", [0, 0, 0], [0, 0, 0, 1]))]
    path = _write(tmp_path, "protobuf", records)
    with FoxgloveMcapReader(path) as r:
        assert {t.name: t.kind for t in r.topics()}["/pose"] == KIND_POSE
        o, _ = list(r.read(["/odom", "/pose"]))
    assert (o.frame_id, o.child_frame_id, o.stamp_ns) == ("odom", "base_link", 7)
    np.testing.assert_allclose(o.T[:3, 3], [1, 0, 0])


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_padded_16uc1_decodes_through_image_codecs(tmp_path: Path, encoding: str) -> None:
    from lookaround_cli.io.image_codecs import decode_depth

    data, step, pixels = _padded_image("16UC1", width=7, height=4, pad=6)
    records = [("/depth", "foxglove.RawImage", 5, ff.raw_image(5, "cam", 7, 4, "16UC1", step, data))]
    (m,) = _read_all(_write(tmp_path, encoding, records))
    depth = decode_depth(m)
    assert depth.shape == (4, 7) and depth.dtype == np.float32
    np.testing.assert_array_equal(depth, pixels[:, :, 0].astype(np.float32) * np.float32(1e-3))


def test_many_small_chunks_keep_log_time_order_and_spans(tmp_path: Path) -> None:
    path = tmp_path / "chunks.mcap"
    records = _mixed_records()
    records.sort(key=lambda r: -r[2])  # written newest first, so chunks overlap in reverse
    ff.write_protobuf_mcap(path, records, chunk_size=64)
    with FoxgloveMcapReader(path) as r:
        assert len(r._summary.chunk_indexes) > 5  # really several chunks
        _check_topics(r)
        stamps = [m.log_ns for m in r.read(["/depth", "/color", "/calib", "/tf_static"])]
    assert stamps == sorted(stamps) and len(stamps) == 8
