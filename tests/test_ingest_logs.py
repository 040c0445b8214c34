"""End-to-end ``lookaround ingest`` on logs written with the libraries' own writers.

Every test writes a log in ``tmp_path`` (ROS 1 bag, ROS 2 sqlite3 / MCAP bag, Foxglove MCAP),
ingests it through the CLI entry point and compares the dataset with the values written: pixels,
depth in metres, intrinsics, and poses composed from TF / odometry at the image stamps.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lookaround_cli.cli.app import main
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.geometry.se3 import make_transform, to_quat_trans
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.io.image_codecs import encode_compressed_depth
from lookaround_cli.io.rosbag_writer import RosLogWriter

S = 1_000_000_000
W, H = 64, 48
INTR = Intrinsics(50.0, 51.0, 31.5, 23.5, W, H)
T0 = 1_700_000_000 * S
OPTICAL = make_transform(np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float).T, np.array([0.1, 0.0, 0.9]))  # base -> optical
MAP_ODOM = make_transform(Rotation.from_euler("z", 10, degrees=True).as_matrix(), np.array([0.5, -0.2, 0.0]))


def odom_base(t_s: float) -> np.ndarray:
    """The robot drives forward 0.5 m/s and turns 20 deg/s."""
    return make_transform(Rotation.from_euler("z", 20 * t_s, degrees=True).as_matrix(), np.array([0.5 * t_s, 0.0, 0.0]))


def colour(i: int) -> np.ndarray:
    rng = np.random.default_rng(i)
    return rng.integers(0, 256, (H, W, 3), dtype=np.uint8)


def depth_m(i: int) -> np.ndarray:
    return (1.0 + 0.01 * i + np.linspace(0, 2, W, dtype=np.float32)[None, :].repeat(H, 0)).astype(np.float32)


def write_ros_log(path, n=10, storage="auto", colour_enc="rgb8", depth_enc="16UC1", compressed=False,
                  pose="tf", tf_rate=4, with_info=True, depth_size=(W, H), frame_dt=0.1):
    """A robot log: colour+depth at 10 Hz, TF map->odom->base_link (dynamic odom at tf_rate x image rate)."""
    with RosLogWriter(path, storage=storage) as w:
        w.write_tf(T0, [("base_link", "camera_color_optical_frame", OPTICAL)], static=True)
        n_tf = n * tf_rate + 1
        for k in range(n_tf):
            t = k * frame_dt / tf_rate
            stamp = T0 + int(round(t * S))
            if pose == "tf":
                w.write_tf(stamp, [("map", "odom", MAP_ODOM), ("odom", "base_link", odom_base(t))])
            else:
                w.write_odometry("/odom", stamp, "odom", "base_link", odom_base(t))
        for i in range(n):
            stamp = T0 + int(round((i * frame_dt + 0.013) * S))  # between TF samples: exercises interpolation
            if with_info:
                w.write_camera_info("/camera/color/camera_info", stamp, "camera_color_optical_frame", INTR)
            if compressed:
                w.write_compressed_color("/camera/color/image_raw/compressed", stamp, "camera_color_optical_frame", colour(i), codec="png")
                fmt = "16UC1; compressedDepth png" if depth_enc == "16UC1" else "32FC1; compressedDepth png"
                w.write_compressed_image("/camera/aligned_depth_to_color/image_raw/compressedDepth", stamp,
                                         "camera_color_optical_frame", encode_compressed_depth(depth_m(i), depth_enc), fmt)
            else:
                w.write_image("/camera/color/image_raw", stamp, "camera_color_optical_frame", colour(i), colour_enc)
                d = depth_m(i) if depth_size == (W, H) else np.ones(depth_size[::-1], np.float32)
                arr = np.rint(d * 1000).astype(np.uint16) if depth_enc == "16UC1" else d
                w.write_image("/camera/aligned_depth_to_color/image_raw", stamp, "camera_color_optical_frame", arr, depth_enc)


def expected_pose(i: int, world: str = "map", frame_dt=0.1) -> np.ndarray:
    t = i * frame_dt + 0.013
    base = odom_base(t)
    return (MAP_ODOM @ base @ OPTICAL) if world == "map" else (base @ OPTICAL)


def ingest(*args) -> int:
    return main(["ingest", *map(str, args)])


def check_dataset(out, n, world="map", exact_rgb=True, depth_tol=0.0005):
    ds = Dataset(out)
    assert len(ds) == n
    assert ds.cameras["cam0"] == INTR
    for i, f in enumerate(ds):
        if exact_rgb:
            np.testing.assert_array_equal(f.rgb, colour(i))
        np.testing.assert_allclose(f.depth, depth_m(i), atol=depth_tol)
        # Interpolated between TF samples: slerp vs exact pose at the stamp differs by the chord error only.
        np.testing.assert_allclose(f.T_world_cam, expected_pose(i, world), atol=2e-4)
    return ds


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_ros2_bag_with_tf_chain(tmp_path, storage):
    write_ros_log(tmp_path / "bag", storage=storage)
    assert ingest(tmp_path / "bag", "--out", tmp_path / "ds", "--rgb-format", "png") == 0
    ds = check_dataset(tmp_path / "ds", 10)
    meta = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert meta["source"]["rgb_topic"] == "/camera/color/image_raw"
    assert meta["source"]["world_frame"] == "map"
    assert meta["ingest"]["stats"]["written"] == 10
    assert ds.records[0].stamp_ns == T0 + int(0.013 * S)


def test_bare_mcap_and_db3_files(tmp_path):
    from lookaround_cli.io.rosbag_writer import storage_file

    write_ros_log(tmp_path / "bag", storage="mcap", n=4)
    assert ingest(storage_file(tmp_path / "bag"), "--out", tmp_path / "ds", "--rgb-format", "png") == 0
    check_dataset(tmp_path / "ds", 4)
    write_ros_log(tmp_path / "bag2", storage="sqlite3", n=4)
    assert ingest(storage_file(tmp_path / "bag2"), "--out", tmp_path / "ds2", "--rgb-format", "png") == 0
    check_dataset(tmp_path / "ds2", 4)


def test_ros1_bag_bgr_32fc1_odometry_pose_source(tmp_path):
    write_ros_log(tmp_path / "a.bag", colour_enc="bgr8", depth_enc="32FC1", pose="odom")
    assert ingest(tmp_path / "a.bag", "--out", tmp_path / "ds", "--rgb-format", "png") == 0
    check_dataset(tmp_path / "ds", 10, world="odom")  # stored in mm: 0.5 mm rounding


def test_two_ros1_bags_are_merged(tmp_path):
    # Split one recording into two bags: TF in one, images in the other.
    write_ros_log(tmp_path / "full.bag")
    from lookaround_cli.io.rosbag_reader import RosbagReader  # noqa: F401  (the reader must exist)
    from rosbags.rosbag1 import Reader, Writer

    with Reader(tmp_path / "full.bag") as r, Writer(tmp_path / "tf.bag") as wa, Writer(tmp_path / "img.bag") as wb:
        conns = {}
        for c in r.connections:
            target = wa if "tf" in c.topic else wb
            conns[c.id] = (target, target.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest,
                                                          callerid=None, latching=1 if c.topic == "/tf_static" else None))
        for c, t, raw in r.messages():
            target, conn = conns[c.id]
            target.write(conn, t, raw)
    assert ingest(tmp_path / "tf.bag", tmp_path / "img.bag", "--out", tmp_path / "ds", "--rgb-format", "png") == 0
    check_dataset(tmp_path / "ds", 10)


def test_compressed_colour_and_compressed_depth(tmp_path):
    write_ros_log(tmp_path / "bag", compressed=True)
    assert ingest(tmp_path / "bag", "--out", tmp_path / "ds", "--rgb-format", "png") == 0
    check_dataset(tmp_path / "ds", 10)
    write_ros_log(tmp_path / "bag32", compressed=True, depth_enc="32FC1")
    assert ingest(tmp_path / "bag32", "--out", tmp_path / "ds32", "--rgb-format", "png") == 0
    check_dataset(tmp_path / "ds32", 10, depth_tol=0.02)  # quantised inverse depth


def test_stride_max_frames_and_window(tmp_path):
    write_ros_log(tmp_path / "bag", n=12)
    assert ingest(tmp_path / "bag", "--out", tmp_path / "ds", "--stride", "3", "--rgb-format", "png") == 0
    ds = Dataset(tmp_path / "ds")
    assert len(ds) == 4
    np.testing.assert_allclose(ds.records[1].T_world_cam, expected_pose(3), atol=2e-4)
    assert ingest(tmp_path / "bag", "--out", tmp_path / "ds2", "--max-frames", "5") == 0
    assert len(Dataset(tmp_path / "ds2")) == 5
    assert ingest(tmp_path / "bag", "--out", tmp_path / "ds3", "--start", "0.25", "--end", "0.75") == 0
    assert len(Dataset(tmp_path / "ds3")) == 5  # frames at 0.3 .. 0.7 s


def test_frames_outside_tf_are_dropped_not_extrapolated(tmp_path):
    # TF only covers the first half of the images.
    with RosLogWriter(tmp_path / "bag") as w:
        w.write_tf(T0, [("base_link", "cam", OPTICAL)], static=True)
        for k in range(6):
            w.write_tf(T0 + k * S // 10, [("odom", "base_link", odom_base(k / 10))])
        for i in range(10):
            st = T0 + i * S // 10
            w.write_camera_info("/camera/color/camera_info", st, "cam", INTR)
            w.write_image("/camera/color/image_raw", st, "cam", colour(i), "rgb8")
            w.write_image("/camera/aligned_depth_to_color/image_raw", st, "cam", np.rint(depth_m(i) * 1000).astype(np.uint16), "16UC1")
    assert ingest(tmp_path / "bag", "--out", tmp_path / "ds") == 0
    ds = Dataset(tmp_path / "ds")
    assert len(ds) == 6
    meta = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert sum(v for k, v in meta["ingest"]["stats"]["dropped"].items() if k.startswith("no pose")) == 4


def test_foxglove_protobuf_and_json(tmp_path):
    import foxglove_factory as ff

    for enc in ("protobuf", "json"):
        recs = []
        q, t = to_quat_trans(OPTICAL)
        recs.append(("/tf_static", "foxglove.FrameTransforms", T0, ff.frame_transforms([ff.frame_transform(T0, "base_link", "cam", t, q)])))
        for k in range(41):
            st = T0 + k * S // 40
            q, t = to_quat_trans(odom_base(k / 40))
            recs.append(("/tf", "foxglove.FrameTransform", st, ff.frame_transform(st, "odom", "base_link", t, q)))
        for i in range(10):
            st = T0 + int(round((i * 0.1 + 0.013) * S))
            recs.append(("/camera/calibration", "foxglove.CameraCalibration", st,
                         ff.calibration(st, "cam", W, H, INTR.K.reshape(-1).tolist(), [], "plumb_bob")))
            recs.append(("/camera/color", "foxglove.RawImage", st, ff.raw_image(st, "cam", W, H, "rgb8", W * 3, colour(i).tobytes())))
            d = np.rint(depth_m(i) * 1000).astype("<u2")
            recs.append(("/camera/depth", "foxglove.RawImage", st, ff.raw_image(st, "cam", W, H, "16UC1", W * 2, d.tobytes())))
        recs.sort(key=lambda r: r[2])
        ff.write_mcap(tmp_path / f"{enc}.mcap", recs, enc)
        assert ingest(tmp_path / f"{enc}.mcap", "--out", tmp_path / f"ds_{enc}", "--rgb-format", "png") == 0
        check_dataset(tmp_path / f"ds_{enc}", 10, world="odom")


def test_distorted_camera_is_undistorted(tmp_path):
    with RosLogWriter(tmp_path / "bag") as w:
        w.write_tf(T0, [("odom", "cam", np.eye(4))], static=False)
        w.write_tf(T0 + S, [("odom", "cam", np.eye(4))], static=False)
        D = [0.1, -0.05, 0.0, 0.0, 0.0]
        img = np.zeros((H, W, 3), np.uint8)
        img[::4] = 255
        for i in range(3):
            st = T0 + (i + 1) * S // 10
            w.write_camera_info("/camera/color/camera_info", st, "cam", INTR, D=D)
            w.write_image("/camera/color/image_raw", st, "cam", img, "rgb8")
            w.write_image("/camera/aligned_depth_to_color/image_raw", st, "cam", np.full((H, W), 1500, np.uint16), "16UC1")
    assert ingest(tmp_path / "bag", "--out", tmp_path / "ds", "--rgb-format", "png") == 0
    ds = Dataset(tmp_path / "ds")
    meta = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert meta["source"]["undistorted"] is True
    expected = cv2.undistort(img, INTR.K, np.array(D))
    # Bilinear remap vs cv2.undistort: same maps, so nearly identical.
    assert np.mean(np.abs(ds[0].rgb.astype(int) - expected.astype(int))) < 2.0
    assert not np.array_equal(ds[0].rgb, img)


# ---- bad input: one clear line, non-zero exit, no dataset -------------------------------------

def run_err(capsys, *args) -> tuple[int, str]:
    rc = main(["ingest", *map(str, args)])
    err = capsys.readouterr().err
    return rc, " ".join(err.split())


def test_missing_camera_info_is_an_error(tmp_path, capsys):
    write_ros_log(tmp_path / "bag", with_info=False)
    rc, err = run_err(capsys, tmp_path / "bag", "--out", tmp_path / "ds")
    assert rc != 0 and "no camera info" in err and "--fx" in err and "Traceback" not in err
    assert not (tmp_path / "ds").exists()
    # ... and works with user intrinsics.
    args = ["--fx", "50", "--fy", "51", "--cx", "31.5", "--cy", "23.5", "--width", str(W), "--height", str(H), "--rgb-format", "png"]
    assert ingest(tmp_path / "bag", "--out", tmp_path / "ds", *args) == 0
    check_dataset(tmp_path / "ds", 10)


def test_unregistered_depth_is_refused(tmp_path, capsys):
    write_ros_log(tmp_path / "bag", depth_size=(32, 24))
    rc, err = run_err(capsys, tmp_path / "bag", "--out", tmp_path / "ds")
    assert rc != 0 and "not registered" in err
    assert not (tmp_path / "ds").exists() and not list(tmp_path.glob(".ds.partial*"))


def test_disconnected_tf_and_different_clocks(tmp_path, capsys):
    with RosLogWriter(tmp_path / "bag") as w:
        w.write_tf(T0, [("odom", "base_link", np.eye(4))])
        w.write_tf(T0 + S, [("odom", "base_link", np.eye(4))])
        w.write_tf(T0, [("camera_link", "cam", np.eye(4))], static=True)  # never connected to base_link
        for i in range(3):
            st = T0 + (i + 1) * S // 10
            w.write_camera_info("/camera/color/camera_info", st, "cam", INTR)
            w.write_image("/camera/color/image_raw", st, "cam", colour(i), "rgb8")
            w.write_image("/camera/aligned_depth_to_color/image_raw", st, "cam", np.full((H, W), 1500, np.uint16), "16UC1")
    rc, err = run_err(capsys, tmp_path / "bag", "--out", tmp_path / "ds", "--fixed-frame", "odom")
    assert rc != 0 and "not connected" in err and "--fixed-frame" in err

    with RosLogWriter(tmp_path / "bag2") as w:  # images in sim time, TF in wall time
        for k in range(100):
            w.write_tf(T0 + k * S // 10, [("odom", "cam", np.eye(4))])
        for i in range(60):
            st = 5 * S + i * S // 10
            w.write_camera_info("/camera/color/camera_info", st, "cam", INTR, log_ns=T0 + i * S // 10)
            w.write_image("/camera/color/image_raw", st, "cam", colour(0), "rgb8", log_ns=T0 + i * S // 10)
            w.write_image("/camera/aligned_depth_to_color/image_raw", st, "cam", np.full((H, W), 1500, np.uint16), "16UC1",
                          log_ns=T0 + i * S // 10)
    rc, err = run_err(capsys, tmp_path / "bag2", "--out", tmp_path / "ds")
    assert rc != 0 and "different clocks" in err


def test_existing_output_needs_overwrite_and_missing_input(tmp_path, capsys):
    write_ros_log(tmp_path / "bag", n=3)
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "mine.txt").write_text("keep me")
    rc, err = run_err(capsys, tmp_path / "bag", "--out", tmp_path / "ds")
    assert rc == 2 and str(tmp_path / "ds") in err
    assert (tmp_path / "ds" / "mine.txt").read_text() == "keep me"
    # --overwrite replaces only a folder lookaround wrote: this one is refused and kept (issue 25)
    rc, err = run_err(capsys, tmp_path / "bag", "--out", tmp_path / "ds", "--overwrite")
    assert rc == 2 and "no lookaround command wrote" in err
    assert (tmp_path / "ds" / "mine.txt").read_text() == "keep me"
    assert ingest(tmp_path / "bag", "--out", tmp_path / "ds2") == 0
    rc, err = run_err(capsys, tmp_path / "bag", "--out", tmp_path / "ds2")
    assert rc == 2 and "--overwrite" in err
    assert ingest(tmp_path / "bag", "--out", tmp_path / "ds2", "--overwrite") == 0
    assert len(Dataset(tmp_path / "ds2")) == 3
    rc, err = run_err(capsys, tmp_path / "nope.bag", "--out", tmp_path / "x")
    assert rc != 0 and "nope.bag" in err and "no such file" in err
    rc, err = run_err(capsys, tmp_path / "nope.bag", "--out", tmp_path / "x", "--debug")
    assert rc != 0


def test_ground_truth_side_file_is_attached(tmp_path):
    write_ros_log(tmp_path / "bag", n=4)
    stamps = [T0 + int(round((i * 0.1 + 0.013) * S)) for i in range(4)]
    gt = {"images": [{"id": 100 + i, "width": W, "height": H, "stamp_ns": s, "file_name": ""} for i, s in enumerate(stamps)],
          "annotations": [{"id": 7, "image_id": 102, "category_id": 3, "bbox": [1, 2, 3, 4], "area": 12, "iscrowd": 0,
                           "instance_id": 5, "segmentation": {"size": [H, W], "counts": "0"}}],
          "categories": [{"id": 3, "name": "bed"}]}
    (tmp_path / "bag" / "ground_truth.json").write_text(json.dumps(gt))
    assert ingest(tmp_path / "bag", "--out", tmp_path / "ds", "--stride", "2") == 0
    ds = Dataset(tmp_path / "ds")
    coco = json.loads(ds.annotation_path().read_text())
    assert [im["id"] for im in coco["images"]] == [0, 1]
    assert coco["images"][1]["file_name"] == ds.records[1].rgb
    assert len(coco["annotations"]) == 1 and coco["annotations"][0]["image_id"] == 1
    assert coco["annotations"][0]["instance_id"] == 5
