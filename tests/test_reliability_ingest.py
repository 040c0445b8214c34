"""Issue 25: a static transform on a channel whose name lacks ``static``: the frames and the edge are
named, the option that fixes it is suggested, and that option gives every frame its pose."""

from __future__ import annotations

import numpy as np

from lookaround_cli.cli.app import main
from lookaround_cli.geometry.se3 import make_transform, to_quat_trans
from lookaround_cli.io.dataset import Dataset

S = 1_000_000_000
T0 = 1_700_000_000 * S
W, H = 32, 24
K = [30.0, 0.0, 15.5, 0.0, 30.0, 11.5, 0.0, 0.0, 1.0]
BASE_CAM = make_transform(np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float).T, np.array([0.1, 0.0, 0.9]))


def _odom_base(t_s: float) -> np.ndarray:
    return make_transform(np.eye(3), np.array([0.5 * t_s, 0.0, 0.0]))


def _write(path, static_topic: str, n: int = 10) -> None:
    import foxglove_factory as ff

    recs = []
    q, t = to_quat_trans(BASE_CAM)
    recs.append((static_topic, "foxglove.FrameTransforms", T0, ff.frame_transforms([ff.frame_transform(T0, "base_link", "cam", t, q)])))
    for k in range(4 * n + 1):
        st = T0 + k * S // 40
        q, t = to_quat_trans(_odom_base(k / 40))
        recs.append(("/tf", "foxglove.FrameTransform", st, ff.frame_transform(st, "odom", "base_link", t, q)))
    for i in range(n):
        st = T0 + i * S // 10
        rgb = np.full((H, W, 3), 10 * i, np.uint8)
        depth = np.full((H, W), 1500, "<u2")
        recs.append(("/camera/calibration", "foxglove.CameraCalibration", st, ff.calibration(st, "cam", W, H, K, [], "plumb_bob")))
        recs.append(("/camera/color", "foxglove.RawImage", st, ff.raw_image(st, "cam", W, H, "rgb8", W * 3, rgb.tobytes())))
        recs.append(("/camera/depth", "foxglove.RawImage", st, ff.raw_image(st, "cam", W, H, "16UC1", W * 2, depth.tobytes())))
    recs.sort(key=lambda r: r[2])
    ff.write_mcap(path, recs, "protobuf")


def test_static_transform_on_a_plain_channel(tmp_path, capsys):
    log = tmp_path / "fixed.mcap"
    _write(log, "/transforms/camera_mount")
    assert main(["ingest", str(log), "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().err
    assert "9: no pose at the image stamp" in out  # the defect: 9 of 10 frames lost
    warning = next(ln for ln in out.splitlines() if ln.startswith("warning:") and "no pose" in ln)
    assert "base_link -> cam" in warning and "/transforms/camera_mount" in warning
    assert "--static-tf-topic /transforms/camera_mount" in warning
    # the suggested option: every frame, with the pose composed through the static edge
    assert main(["ingest", str(log), "--out", str(tmp_path / "b"), "--static-tf-topic", "/transforms/camera_mount"]) == 0
    out = capsys.readouterr().err
    assert "no pose" not in out
    ds = Dataset(tmp_path / "b")
    assert len(ds) == 10
    for i, r in enumerate(ds.records):
        np.testing.assert_allclose(r.T_world_cam, _odom_base(0.1 * i) @ BASE_CAM, atol=1e-6)


def test_no_frame_with_a_pose_names_the_edge_too(tmp_path, capsys):
    """When no frame at all gets a pose, the error itself says which edge and which option."""
    import foxglove_factory as ff

    # the only sample of the mount edge comes after every image: no lookup can use it
    q, t = to_quat_trans(BASE_CAM)
    late = T0 + 5 * S
    records = [(("/mount", "foxglove.FrameTransforms", late, ff.frame_transforms([ff.frame_transform(late, "base_link", "cam", t, q)])))]
    for k in range(3):
        st = T0 + k * S // 10
        qq, tt = to_quat_trans(_odom_base(k / 10))
        records.append(("/tf", "foxglove.FrameTransform", st, ff.frame_transform(st, "odom", "base_link", tt, qq)))
        records.append(("/camera/calibration", "foxglove.CameraCalibration", st, ff.calibration(st, "cam", W, H, K, [], "plumb_bob")))
        records.append(("/camera/color", "foxglove.RawImage", st, ff.raw_image(st, "cam", W, H, "rgb8", W * 3, bytes(W * H * 3))))
        records.append(("/camera/depth", "foxglove.RawImage", st, ff.raw_image(st, "cam", W, H, "16UC1", W * 2,
                                                                               np.full((H, W), 1500, "<u2").tobytes())))
    records.sort(key=lambda r: r[2])
    ff.write_mcap(tmp_path / "late2.mcap", records, "json")
    rc = main(["ingest", str(tmp_path / "late2.mcap"), "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("error: no frame got a pose")
    assert "base_link -> cam on /mount" in err and "--static-tf-topic /mount" in err
    assert not (tmp_path / "c").exists()
