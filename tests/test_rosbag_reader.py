"""ROS 1 / ROS 2 logs written with RosLogWriter and read back with RosbagReader."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.geometry.se3 import make_transform
from lookaround_cli.io.image_codecs import (
    compressed_depth_format, decode_color, decode_depth, encode_compressed_color, encode_compressed_depth,
)
from lookaround_cli.io.messages import (
    KIND_CAMERA_INFO, KIND_COMPRESSED, KIND_IMAGE, KIND_ODOMETRY, KIND_POSE, KIND_TF, KIND_TF_STATIC,
    CameraInfoMsg, ImageMsg, PoseMsg, TransformMsg,
)
from lookaround_cli.io.rosbag_reader import NotRos2Mcap, RosbagReader
from lookaround_cli.io.rosbag_writer import RosLogWriter, image_payload, storage_file

RNG = np.random.default_rng(3)
H, W = 5, 6
T0 = 1_700_000_000_123_456_789  # stamps with all nanosecond digits set
DT = 100_000_000
N = 3
INTR = Intrinsics(fx=525.5, fy=524.25, cx=2.5, cy=1.75, width=W, height=H)
D = [0.1, -0.02, 0.001, 0.0005, 0.003]

RGB = RNG.integers(0, 256, (H, W, 3), dtype=np.uint8)
GREY = RNG.integers(0, 256, (H, W), dtype=np.uint8)
RGB16 = RNG.integers(0, 65536, (H, W, 3), dtype=np.uint16)
MM = RNG.integers(1, 65536, (H, W), dtype=np.uint16)
METRES = RNG.uniform(0.3, 9.0, (H, W)).astype(np.float32)
METRES[0, 0] = np.nan
FLAT = np.full((8, 10, 3), (200, 100, 50), np.uint8)
SMOOTH = np.stack(np.broadcast_arrays(np.arange(32)[None, :] * 6, np.arange(24)[:, None] * 8, 128), axis=2).astype(np.uint8)


def scale16(a: np.ndarray) -> np.ndarray:
    return np.round(a.astype(np.float64) * 255.0 / 65535.0).astype(np.uint8)


# topic -> (encoding, array, step padding, big-endian, decoder, expected)
RAW = {
    "/img/rgb8": ("rgb8", RGB, 5, False, decode_color, RGB),
    "/img/bgr8": ("bgr8", RGB, 0, False, decode_color, RGB),
    "/img/rgba8": ("rgba8", RGB, 3, False, decode_color, RGB),
    "/img/bgra8": ("bgra8", RGB, 0, False, decode_color, RGB),
    "/img/mono8": ("mono8", GREY, 2, False, decode_color, np.repeat(GREY[:, :, None], 3, axis=2)),
    "/img/rgb16": ("rgb16", RGB16, 0, True, decode_color, scale16(RGB16)),
    "/img/bgr16": ("bgr16", RGB16, 4, False, decode_color, scale16(RGB16)),
    "/img/bayer_rggb8": ("bayer_rggb8", FLAT, 2, False, decode_color, FLAT),
    "/img/bayer_gbrg8": ("bayer_gbrg8", FLAT, 0, False, decode_color, FLAT),
    "/depth/16uc1": ("16UC1", MM, 0, False, decode_depth, MM.astype(np.float32) * np.float32(1e-3)),
    "/depth/16uc1_be_padded": ("16UC1", MM, 6, True, decode_depth, MM.astype(np.float32) * np.float32(1e-3)),
    "/depth/mono16": ("mono16", MM, 2, True, decode_depth, MM.astype(np.float32) * np.float32(1e-3)),
    "/depth/32fc1_be_padded": ("32FC1", METRES, 8, True, decode_depth, np.nan_to_num(METRES, nan=0.0)),
    "/depth/32fc1": ("32FC1", METRES, 0, False, decode_depth, np.nan_to_num(METRES, nan=0.0)),
}
MM_EXACT = RNG.integers(0, 9000, (H, W)).astype(np.uint16)
COMPRESSED = {
    "/img/jpeg/compressed": (*encode_compressed_color(SMOOTH, "jpeg", 95), decode_color, SMOOTH),
    "/img/png/compressed": (*encode_compressed_color(RGB, "png"), decode_color, RGB),
    "/depth/compressedDepth16": (encode_compressed_depth(MM_EXACT / 1000.0, "16UC1"), compressed_depth_format("16UC1"),
                                 decode_depth, MM_EXACT.astype(np.float32) * np.float32(1e-3)),
    "/depth/compressedDepth32": (encode_compressed_depth(METRES, "32FC1"), compressed_depth_format("32FC1"),
                                 decode_depth, np.nan_to_num(METRES, nan=0.0)),
}


def pose(i: int, seed: int) -> np.ndarray:
    r = Rotation.from_rotvec(np.array([0.1, -0.2, 0.3]) * (i + 1) * seed)
    return make_transform(r.as_matrix(), np.array([0.5 * i, -1.25 * seed, 0.125 + i]))


def write_log(path: Path, storage: str, frame_prefix: str = "") -> Path:
    """A small log with every supported message kind; N samples per topic."""
    f = frame_prefix
    with RosLogWriter(path, storage) as w:
        w.write_tf(T0, [(f + "base_link", f + "camera_optical", pose(0, 9))], static=True)
        for i in range(N):
            t = T0 + i * DT
            for topic, (enc, arr, pad, be, _, _) in RAW.items():
                row = image_payload(arr, enc)[3]
                w.write_image(topic, t, f + "camera_optical", arr, enc, step=row + pad if pad else None, bigendian=be)
            for topic, (data, fmt, _, _) in COMPRESSED.items():
                w.write_compressed_image(topic, t, f + "camera_optical", data, fmt)
            w.write_camera_info("/camera/camera_info", t, f + "camera_optical", INTR, D=D)
            w.write_tf(t, [(f + "map", f + "odom", pose(i, 1)), (f + "odom", f + "base_link", pose(i, 2))])
            w.write_odometry("/odom", t, f + "odom", f + "base_link", pose(i, 3))
            w.write_pose("/pose", t, f + "map", pose(i, 4))
            # Log time 1 ms after the stamp, to tell the two apart.
            w.write_pose("/pose_cov", t, f + "map", pose(i, 5), with_covariance=True, log_ns=t + 1_000_000)
    return path


STORAGES = ["ros1", "sqlite3", "mcap", "bare_db3", "bare_mcap"]


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("logs")
    out = {
        "ros1": write_log(root / "log.bag", "ros1", frame_prefix="/"),  # ROS 1 style leading slashes
        "sqlite3": write_log(root / "sq", "sqlite3"),
        "mcap": write_log(root / "mc", "mcap"),
    }
    for name, src in (("bare_db3", "sq"), ("bare_mcap", "mc")):
        f = storage_file(root / src)
        out[name] = Path(shutil.copy(f, root / f"bare{f.suffix}"))
    return out


@pytest.mark.parametrize("storage", STORAGES)
def test_every_encoding_round_trips(logs: dict[str, Path], storage: str) -> None:
    topics = [*RAW, *COMPRESSED]
    seen = {t: 0 for t in topics}
    with RosbagReader(logs[storage]) as r:
        for m in r.read(topics):
            assert isinstance(m, ImageMsg) and m.frame_id == "camera_optical"
            seen[m.topic] += 1
            if m.topic in RAW:
                enc, _, _, be, decode, expected = RAW[m.topic]
                assert not m.compressed and m.encoding == enc and m.is_bigendian == be
                np.testing.assert_array_equal(decode(m), expected, err_msg=m.topic)
                continue
            data, fmt, decode, expected = COMPRESSED[m.topic]
            assert m.compressed and m.encoding == fmt
            got = decode(m)
            if "jpeg" in m.topic:
                assert np.abs(got.astype(int) - expected).mean() < 4
            elif m.topic.endswith("32"):
                valid = expected > 0
                assert (got[~valid] == 0).all()
                assert (np.abs(got - expected)[valid] <= expected[valid] ** 2 / 10100.0 * 1.01 + 1e-6).all()
            else:
                np.testing.assert_array_equal(got, expected, err_msg=m.topic)
    assert seen == {t: N for t in topics}


@pytest.mark.parametrize("storage", STORAGES)
def test_topics_kinds_counts_spans_and_peek(logs: dict[str, Path], storage: str) -> None:
    with RosbagReader(logs[storage]) as r:
        assert ("ROS 1" if storage == "ros1" else "ROS 2") in r.description
        topics = {t.name: t for t in r.topics()}
    assert set(topics) == {*RAW, *COMPRESSED, "/camera/camera_info", "/tf", "/tf_static", "/odom", "/pose", "/pose_cov"}
    kinds = {n: t.kind for n, t in topics.items()}
    assert kinds["/tf"] == KIND_TF and kinds["/tf_static"] == KIND_TF_STATIC
    assert kinds["/odom"] == KIND_ODOMETRY and kinds["/pose"] == KIND_POSE and kinds["/pose_cov"] == KIND_POSE
    assert kinds["/camera/camera_info"] == KIND_CAMERA_INFO
    assert all(kinds[n] == KIND_IMAGE for n in RAW) and all(kinds[n] == KIND_COMPRESSED for n in COMPRESSED)
    assert topics["/tf_static"].count == 1 and (topics["/tf_static"].start_ns, topics["/tf_static"].end_ns) == (T0, T0)
    info = topics["/pose_cov"]  # log times are stamps + 1 ms
    assert info.count == N and (info.start_ns, info.end_ns) == (T0 + 1_000_000, T0 + (N - 1) * DT + 1_000_000)
    assert topics["/odom"].rate_hz == pytest.approx(1e9 / DT)
    depth = topics["/depth/16uc1_be_padded"]
    assert (depth.encoding, depth.frame_id, depth.width, depth.height) == ("16UC1", "camera_optical", W, H)
    assert topics["/depth/compressedDepth32"].encoding == "32FC1; compressedDepth png"
    assert (topics["/depth/compressedDepth32"].width, topics["/depth/compressedDepth32"].height) == (W, H)
    assert (topics["/img/jpeg/compressed"].width, topics["/img/jpeg/compressed"].height) == (32, 24)
    ci = topics["/camera/camera_info"]
    assert (ci.frame_id, ci.width, ci.height) == ("camera_optical", W, H)


@pytest.mark.parametrize("storage", STORAGES)
def test_camera_info_tf_odometry_pose_values(logs: dict[str, Path], storage: str) -> None:
    with RosbagReader(logs[storage]) as r:
        msgs = list(r.read(["/camera/camera_info", "/tf", "/tf_static", "/odom", "/pose", "/pose_cov"]))
    log_times = [m.log_ns for m in msgs]
    assert log_times == sorted(log_times)
    infos = [m for m in msgs if isinstance(m, CameraInfoMsg)]
    assert [m.stamp_ns for m in infos] == [T0 + i * DT for i in range(N)]
    for m in infos:
        assert m.K == [INTR.fx, 0.0, INTR.cx, 0.0, INTR.fy, INTR.cy, 0.0, 0.0, 1.0]
        assert m.D == D and m.distortion_model == "plumb_bob" and (m.width, m.height) == (W, H)
        assert Intrinsics.from_K(m.K, m.width, m.height) == INTR
    tfs = [m for m in msgs if isinstance(m, TransformMsg)]
    static = [m for m in tfs if m.static]
    assert len(static) == 1 and (static[0].parent, static[0].child, static[0].topic) == ("base_link", "camera_optical", "/tf_static")
    np.testing.assert_allclose(static[0].T, pose(0, 9), atol=1e-12)
    dynamic = [m for m in tfs if not m.static]
    assert len(dynamic) == 2 * N
    for k, m in enumerate(dynamic):
        i = k // 2
        assert m.stamp_ns == T0 + i * DT and m.log_ns == m.stamp_ns
        expected = ("map", "odom", pose(i, 1)) if k % 2 == 0 else ("odom", "base_link", pose(i, 2))
        assert (m.parent, m.child) == expected[:2]
        np.testing.assert_allclose(m.T, expected[2], atol=1e-12)
    poses = {t: [m for m in msgs if isinstance(m, PoseMsg) and m.topic == t] for t in ("/odom", "/pose", "/pose_cov")}
    for topic, seed, frame, child in (("/odom", 3, "odom", "base_link"), ("/pose", 4, "map", None), ("/pose_cov", 5, "map", None)):
        assert len(poses[topic]) == N
        for i, m in enumerate(poses[topic]):
            assert (m.frame_id, m.child_frame_id, m.stamp_ns) == (frame, child, T0 + i * DT)
            np.testing.assert_allclose(m.T, pose(i, seed), atol=1e-12)
    assert [m.log_ns for m in poses["/pose_cov"]] == [T0 + i * DT + 1_000_000 for i in range(N)]


def test_image_payload_is_not_copied(logs: dict[str, Path]) -> None:
    with RosbagReader(logs["mcap"]) as r:
        m = next(iter(r.read(["/img/rgb8"])))
    assert isinstance(m.data, np.ndarray) and m.data.base is not None  # a view of the raw message


def test_two_ros1_bags_are_merged_in_log_time_order(tmp_path: Path) -> None:
    a, b = tmp_path / "a.bag", tmp_path / "b.bag"
    with RosLogWriter(a) as w:
        for i in range(0, 6, 2):
            w.write_odometry("/odom", T0 + i, "odom", "base_link", pose(i, 1))
        w.write_tf(T0, [("base_link", "cam", pose(0, 2))], static=True)
    with RosLogWriter(b) as w:
        for i in range(1, 6, 2):
            w.write_odometry("/odom", T0 + i, "odom", "base_link", pose(i, 1))
        w.write_camera_info("/info", T0 + 3, "cam", INTR)
    with RosbagReader([a, b]) as r:
        assert r.description == "ROS 1 bags (2 files, merged)"
        topics = {t.name: t for t in r.topics()}
        assert (topics["/odom"].count, topics["/odom"].start_ns, topics["/odom"].end_ns) == (6, T0, T0 + 5)
        assert set(topics) == {"/odom", "/tf_static", "/info"}
        msgs = list(r.read(["/odom", "/info"]))
    assert [m.stamp_ns for m in msgs if isinstance(m, PoseMsg)] == [T0 + i for i in range(6)]
    assert [m.log_ns for m in msgs] == sorted(m.log_ns for m in msgs)
    for m in msgs:
        if isinstance(m, PoseMsg):
            np.testing.assert_allclose(m.T, pose(m.stamp_ns - T0, 1), atol=1e-12)


def _small_log(path: Path, storage: str, close: bool = True) -> Path:
    w = RosLogWriter(path, storage)
    for i in range(4):
        w.write_image("/rgb", T0 + i, "cam", RGB, "rgb8")
    w.close() if close else w.abort()
    return path


def test_unindexed_and_truncated_ros1_bags_say_reindex(tmp_path: Path) -> None:
    unindexed = _small_log(tmp_path / "interrupted.bag", "ros1", close=False)
    with pytest.raises(InputError, match=r"interrupted\.bag.*not indexed.*rosbag reindex"):
        RosbagReader(unindexed)
    good = _small_log(tmp_path / "good.bag", "ros1")
    cut = tmp_path / "cut.bag"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(InputError, match=r"cut\.bag.*rosbag reindex"):
        RosbagReader([good, cut])
    active = tmp_path / "rec.bag.active"  # what `rosbag record` leaves while recording
    shutil.copy(unindexed, active)
    with pytest.raises(InputError, match=r"rec\.bag\.active.*rosbag reindex"):
        RosbagReader(active)


def test_damaged_ros2_logs(tmp_path: Path) -> None:
    good = storage_file(_small_log(tmp_path / "mc", "mcap"))
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(InputError, match=r"cut\.mcap.*truncated.*mcap recover"):
        RosbagReader(cut)
    db = storage_file(_small_log(tmp_path / "sq", "sqlite3"))
    cut_db = tmp_path / "cut.db3"
    cut_db.write_bytes(db.read_bytes()[: db.stat().st_size // 2])
    with pytest.raises(InputError, match=r"cut\.db3.*ros2 bag reindex"):
        RosbagReader(cut_db)


def test_missing_empty_and_mixed_inputs(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"nothere\.bag: no such file"):
        RosbagReader(tmp_path / "nothere.bag")
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(InputError, match=r"empty\.mcap: file is empty"):
        RosbagReader(tmp_path / "empty.mcap")
    (tmp_path / "folder").mkdir()
    with pytest.raises(InputError, match=r"folder: not a ROS 2 bag directory"):
        RosbagReader(tmp_path / "folder")
    bag = _small_log(tmp_path / "a.bag", "ros1")
    mc = _small_log(tmp_path / "mc", "mcap")
    with pytest.raises(InputError, match="mix ROS 1"):
        RosbagReader([bag, mc])
    with pytest.raises(OutputExistsError):
        RosLogWriter(bag)
    with RosbagReader(bag) as r:
        with pytest.raises(InputError, match=r"no topic /nope.*available: /rgb"):
            list(r.read(["/nope"]))


def test_bag_folder_without_metadata_and_odd_file_names(tmp_path: Path) -> None:
    mc = _small_log(tmp_path / "mc", "mcap")
    (mc / "metadata.yaml").unlink()  # what a crashed `ros2 bag record` leaves behind
    with RosbagReader(mc) as r:
        assert "without metadata.yaml" in r.description
        assert [m.stamp_ns for m in r.read(["/rgb"])] == [T0 + i for i in range(4)]
    odd = tmp_path / "recording.log"  # an MCAP without its suffix: opened through a symlink
    shutil.copy(storage_file(mc), odd)
    with RosbagReader(odd) as r:
        assert [t.name for t in r.topics()] == ["/rgb"]
        np.testing.assert_array_equal(decode_color(next(iter(r.read(["/rgb"])))), RGB)


def test_db3_without_message_definitions_uses_standard_types(tmp_path: Path) -> None:
    # ROS 2 Humble's sqlite3 storage stores no message definitions.
    import sqlite3

    db = Path(shutil.copy(storage_file(_small_log(tmp_path / "sq", "sqlite3")), tmp_path / "humble.db3"))
    con = sqlite3.connect(db)
    con.execute("DROP TABLE message_definitions")
    con.execute("DROP TABLE schema")
    con.commit()
    con.close()
    with RosbagReader(db) as r:
        msgs = list(r.read(["/rgb"]))
    assert len(msgs) == 4
    np.testing.assert_array_equal(decode_color(msgs[0]), RGB)


def test_foxglove_mcap_raises_not_ros2(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "foxglove.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="test")
        sid = w.register_schema("foxglove.FrameTransform", "jsonschema", b"{}")
        cid = w.register_channel("/tf", "json", sid)
        w.add_message(cid, log_time=T0, data=b"{}", publish_time=T0)
        w.finish()
    with pytest.raises(NotRos2Mcap, match=r"foxglove\.mcap.*not 'ros2'"):
        RosbagReader(path)
    assert issubclass(NotRos2Mcap, InputError)
