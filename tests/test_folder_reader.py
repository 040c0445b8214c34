"""Folder inputs: real third-party folders from ../shared/data and small synthetic layouts."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lookaround_cli.errors import InputError
from lookaround_cli.geometry import se3
from lookaround_cli.io.dataset import Dataset, DatasetWriter
from lookaround_cli.io.folder import (
    FolderOptions,
    associate_by_stamp,
    decode_depth,
    detect_folder_layout,
    ingest_folder,
    iter_folder_frames,
    read_depth_file,
    read_folder_intrinsics,
    read_intrinsics_file,
)
from lookaround_cli.io.ingest_stats import IngestStats

W, H = 16, 12


def _ingest(src: Path, out: Path, opts: FolderOptions | None = None, **kw) -> tuple[Dataset, IngestStats]:
    with DatasetWriter(out) as w:
        stats = ingest_folder(src, w, opts, episode="ep", **kw)
    return Dataset(out), stats


def _write_rgb(path: Path, w: int = W, h: int = H, value: int = 100) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    img = np.full((h, w, 3), value, np.uint8)
    img[:, : w // 2, 0] = 200
    assert cv2.imwrite(str(path), img)


def _write_depth(path: Path, raw: int | np.ndarray, w: int = W, h: int = H) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    arr = np.full((h, w), raw, np.uint16) if np.isscalar(raw) else raw.astype(np.uint16)
    assert cv2.imwrite(str(path), arr)


# ---------------------------------------------------------------------------------------------
# real folders


def test_livingroom_ingest(shared_data: Path, tmp_path: Path) -> None:
    src = shared_data / "open3d_livingroom"
    assert detect_folder_layout(src) == "posed-folder"
    ds, stats = _ingest(src, tmp_path / "ds", stride=5, end=61)
    assert len(ds) == stats.written == 13
    assert ds.cameras["camera"] == ds.intrinsics(0)
    intr = ds.intrinsics(0)
    # camera_primesense.json stores the matrix column-major: cx, cy are its 7th and 8th values.
    assert (intr.fx, intr.fy, intr.cx, intr.cy, intr.width, intr.height) == (525.0, 525.0, 319.5, 239.5, 640, 480)
    np.testing.assert_allclose(ds.poses()[0], np.eye(4), atol=1e-7)
    assert ds.records[1].extra["source_index"] == 5
    assert ds.stamps_ns()[1] == round(5 * 1e9 / 30)
    # JPEG colour is copied byte for byte.
    assert (ds.root / ds.records[0].rgb).read_bytes() == (src / "image" / "00000.jpg").read_bytes()
    assert 1.0 < stats.depth_median_m < 2.5 and stats.depth_max_m < 4.0
    assert stats.path_length_m > 0.3 and not stats.dropped
    assert ds.meta["source"]["inputs"][0]["pose_format"] == "open3d-log"
    assert ds.meta["source"]["inputs"][0]["world_up"].startswith("as given")


def test_open3d_rgbd_association(shared_data: Path, tmp_path: Path) -> None:
    opts = FolderOptions(fx=525, fy=525, cx=319.5, cy=239.5)
    frames = list(iter_folder_frames(shared_data / "open3d_rgbd", opts))
    assert [f.rgb_path.name for f in frames] == [f"{i:05d}.jpg" for i in range(5)]
    assert all(f.depth_path.parent.name == "depth" for f in frames)
    ds, stats = _ingest(shared_data / "open3d_rgbd", tmp_path / "ds", opts)
    assert len(ds) == 5
    assert ds.meta["source"]["inputs"][0]["association"] == "rgbd.match"
    np.testing.assert_allclose(ds.poses()[0][:3, 3], [-0.31057997, 0.57301224, 2.12648002], atol=1e-7)
    assert 1.0 < stats.depth_median_m < 2.5


def test_slambook2_xyzquat(shared_data: Path, tmp_path: Path) -> None:
    opts = FolderOptions(fx=518.0, fy=519.0, cx=325.5, cy=253.5)
    ds, stats = _ingest(shared_data / "slambook2_rgbd", tmp_path / "ds", opts)
    assert len(ds) == 5 and ds.records[0].extra["source_rgb"] == "1.png"
    first = [float(x) for x in (shared_data / "slambook2_rgbd" / "pose.txt").read_text().split()[:7]]
    np.testing.assert_allclose(ds.poses()[0], se3.from_quat_trans(np.array(first[3:]), np.array(first[:3])), atol=1e-9)
    assert 1.5 < stats.depth_median_m < 4.0


@pytest.mark.parametrize(("name", "encoding", "scale"), [
    ("TUM_depth.png", "scaled", 5000.0),
    ("NYU_depth.pgm", "nyu-disparity", 1000.0),
    ("SUN_depth.png", "sun-rotated", 1000.0),
])
def test_single_frame_depth_decoding(shared_data: Path, name: str, encoding: str, scale: float) -> None:
    d = read_depth_file(shared_data / "single_frames" / name, FolderOptions(depth_encoding=encoding), scale)
    assert d.dtype == np.float32 and d.shape == (480, 640)
    valid = d > 0
    assert valid.mean() > 0.6
    assert 0.5 < float(np.median(d[valid])) < 8.0
    assert float(d[valid].max()) < 12.0


# ---------------------------------------------------------------------------------------------
# synthetic TUM folder


def _gt_pose(t_s: np.ndarray) -> np.ndarray:
    """Known trajectory: x = 0.5 t, y = 0.1, z = -0.2 t; yaw about z = 0.3 t rad."""
    T = np.tile(np.eye(4), (len(t_s), 1, 1))
    T[:, :3, :3] = Rotation.from_rotvec(np.outer(0.3 * t_s, [0, 0, 1])).as_matrix()
    T[:, :3, 3] = np.stack([0.5 * t_s, np.full_like(t_s, 0.1), -0.2 * t_s], axis=1)
    return T


def _make_tum(root: Path) -> tuple[np.ndarray, np.ndarray]:
    t0 = 1305031102.0
    rgb_t = 0.503 + np.arange(8) / 10.0  # 0.503 .. 1.203 s after t0, between ground-truth samples
    depth_t = rgb_t + 0.005
    depth_t[3] += 0.1  # frame 3 has no depth within 20 ms
    lines_rgb, lines_depth = ["# color images"], ["# depth maps"]
    for i, (tr, td) in enumerate(zip(rgb_t, depth_t)):
        lines_rgb.append(f"{t0 + tr:.6f} rgb/{t0 + tr:.6f}.png")
        lines_depth.append(f"{t0 + td:.6f} depth/{t0 + td:.6f}.png")
        _write_rgb(root / "rgb" / f"{t0 + tr:.6f}.png", value=10 * i)
        _write_depth(root / "depth" / f"{t0 + td:.6f}.png", 5000 + 500 * i)  # 1.0, 1.1, ... m at scale 5000
    (root / "rgb.txt").write_text("\n".join(lines_rgb) + "\n")
    (root / "depth.txt").write_text("\n".join(lines_depth) + "\n")
    gt_t = np.arange(0.0, 1.0501, 0.01)  # ground truth at 100 Hz up to 1.05 s: later frames have no pose
    gt = _gt_pose(gt_t)
    gt_lines = ["# timestamp tx ty tz qx qy qz qw"]
    for t, T in zip(gt_t, gt):
        q, p = se3.to_quat_trans(T)
        gt_lines.append(f"{t0 + t:.4f} " + " ".join(f"{x:.9f}" for x in (*p, *q)))
    (root / "groundtruth.txt").write_text("\n".join(gt_lines) + "\n")
    (root / "intrinsics.json").write_text(json.dumps({"fx": 10.0, "fy": 10.0, "cx": 7.5, "cy": 5.5}))
    return rgb_t, depth_t


def test_tum_folder_interpolates_and_drops(tmp_path: Path) -> None:
    src = tmp_path / "rgbd_dataset_freiburg1_test"
    rgb_t, _ = _make_tum(src)
    assert detect_folder_layout(src) == "tum"
    ds, stats = _ingest(src, tmp_path / "ds")
    # frame 3: no depth within 20 ms; frames at 1.103 and 1.203 s: after the groundtruth span (no extrapolation).
    assert stats.written == 5 and len(ds) == 5
    assert stats.dropped == {"no depth within 20 ms": 1, "no pose (outside the groundtruth time span)": 2}
    kept = np.array([0, 1, 2, 4, 5])
    expected = _gt_pose(rgb_t[kept])
    np.testing.assert_allclose(ds.poses(), expected, atol=1e-6)
    assert ds.stamps_ns()[0] == 1305031102_503000000
    # TUM depth scale 5000: raw 5000 + 500 i -> 1 + 0.1 i m.
    np.testing.assert_allclose(ds.load_depth(1), 1.1, atol=1e-3)
    assert stats.depth_min_m == pytest.approx(1.0, abs=1e-3) and stats.depth_max_m == pytest.approx(1.5, abs=1e-3)
    steps = np.linalg.norm(np.diff(expected[:, :3, 3], axis=0), axis=1).sum()
    assert stats.path_length_m == pytest.approx(steps, rel=1e-6)


def test_tum_pose_gap_is_not_bridged(tmp_path: Path) -> None:
    src = tmp_path / "tum"
    _make_tum(src)
    lines = (src / "groundtruth.txt").read_text().splitlines()
    # Remove ground truth between 0.55 s and 0.85 s: colour frames at 0.6, 0.7, 0.8 s fall in the gap.
    keep = [ln for ln in lines if ln.startswith("#") or not (0.55 < float(ln.split()[0]) - 1305031102.0 < 0.85)]
    (src / "groundtruth.txt").write_text("\n".join(keep) + "\n")
    frames = list(iter_folder_frames(src, FolderOptions(max_pose_gap_s=0.1)))
    reasons = [f.drop_reason for f in frames]
    assert reasons[1] == reasons[2] == "no pose (groundtruth gap over 0.1 s)"
    assert reasons[0] is None and frames[1].T_world_cam is None


def test_associate_by_stamp_is_one_to_one() -> None:
    a = np.array([0, 100, 200, 300], np.int64)
    b = np.array([1000, 210, 8, 5], np.int64)  # unsorted on purpose
    np.testing.assert_array_equal(associate_by_stamp(a, b, 20), [3, -1, 1, -1])
    # Two colour stamps want the same depth: the closer one gets it.
    np.testing.assert_array_equal(associate_by_stamp(np.array([0, 10]), np.array([6]), 20), [-1, 0])


def test_missing_intrinsics_names_tum_calibration(tmp_path: Path) -> None:
    src = tmp_path / "rgbd_dataset_freiburg1_xyz"
    _make_tum(src)
    (src / "intrinsics.json").unlink()
    with pytest.raises(InputError, match="freiburg1: folder.fx 517.3"):
        _ingest(src, tmp_path / "ds")
    assert not (tmp_path / "ds").exists()


# ---------------------------------------------------------------------------------------------
# synthetic posed folders


def _make_scannet(root: Path, n: int = 4) -> list[np.ndarray]:
    poses = []
    for i in range(n):
        _write_rgb(root / "color" / f"{i}.jpg", value=20 * i)
        _write_depth(root / "depth" / f"{i}.png", 1500)
        T = se3.make_transform(Rotation.from_euler("y", 0.1 * i).as_matrix(), [0.1 * i, 0.0, 0.0])
        poses.append(T)
        (root / "pose").mkdir(exist_ok=True)
        np.savetxt(root / "pose" / f"{i}.txt", T, fmt="%.9f")
    K4 = np.eye(4)
    K4[:3, :3] = [[12.0, 0, 7.5], [0, 11.0, 5.5], [0, 0, 1]]
    (root / "intrinsic").mkdir()
    np.savetxt(root / "intrinsic" / "intrinsic_color.txt", K4)
    return poses


def test_scannet_matrix_folder(tmp_path: Path) -> None:
    src = tmp_path / "scene0000_00"
    poses = _make_scannet(src)
    (src / "pose" / "2.txt").write_text("-inf -inf -inf -inf\n" * 4)  # ScanNet marks lost tracking so
    ds, stats = _ingest(src, tmp_path / "ds")
    assert stats.written == 3 and stats.dropped == {"invalid pose (non-finite or not a rotation)": 1}
    np.testing.assert_allclose(ds.poses(), np.stack([poses[0], poses[1], poses[3]]), atol=1e-8)
    intr = ds.intrinsics(0)
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == (12.0, 11.0, 7.5, 5.5)
    assert ds.meta["source"]["inputs"][0]["pose_format"] == "matrix-folder"
    np.testing.assert_allclose(ds.load_depth(0), 1.5)


def test_gl_and_inverted_conventions(tmp_path: Path) -> None:
    src = tmp_path / "scene"
    poses = _make_scannet(src, n=2)
    gl = list(iter_folder_frames(src, FolderOptions(pose_convention="gl")))
    np.testing.assert_allclose(gl[1].T_world_cam, poses[1] @ np.diag([1.0, -1.0, -1.0, 1.0]), atol=1e-8)
    inv = list(iter_folder_frames(src, FolderOptions(invert_poses=True)))
    np.testing.assert_allclose(inv[1].T_world_cam @ poses[1], np.eye(4), atol=1e-8)


def test_kitti_and_stride_max_frames(tmp_path: Path) -> None:
    src = tmp_path / "kitti_like"
    for i in range(6):
        _write_rgb(src / "image" / f"{i:06d}.png")
        _write_depth(src / "depth" / f"{i:06d}.png", 2000)
    rows = [np.hstack([np.eye(3), [[i], [0], [0]]]).reshape(-1) for i in range(6)]
    (src / "poses.txt").write_text("\n".join(" ".join(f"{x:g}" for x in r) for r in rows) + "\n")
    opts = FolderOptions(fx=10, fy=10, cx=7.5, cy=5.5, frame_rate=10.0)
    ds, stats = _ingest(src, tmp_path / "ds", opts, stride=2, start=1, max_frames=2)
    assert ds.meta["source"]["inputs"][0]["pose_format"] == "kitti"
    np.testing.assert_allclose(ds.poses()[:, 0, 3], [1.0, 3.0])
    np.testing.assert_array_equal(ds.stamps_ns(), [100_000_000, 300_000_000])
    # PNG colour is copied as is.
    assert ds.records[0].rgb.endswith(".png")


def test_depth_not_registered_raises(tmp_path: Path) -> None:
    src = tmp_path / "f"
    _write_rgb(src / "rgb" / "0.png")
    _write_depth(src / "depth" / "0.png", 1000, w=W // 2, h=H // 2)
    (src / "pose.txt").write_text("0 0 0 0 0 0 1\n")
    with pytest.raises(InputError, match="not registered to colour"):
        _ingest(src, tmp_path / "ds", FolderOptions(fx=10, fy=10, cx=7.5, cy=5.5))
    assert not (tmp_path / "ds").exists()


def test_count_mismatch_raises_unless_associated(tmp_path: Path) -> None:
    src = tmp_path / "f"
    for i in range(3):
        _write_rgb(src / "color" / f"{i}.png")
    for i in range(2):
        _write_depth(src / "depth" / f"{i}.png", 1000)
    (src / "pose.txt").write_text("0 0 0 0 0 0 1\n0.1 0 0 0 0 0 1\n")
    opts = FolderOptions(fx=10, fy=10, cx=7.5, cy=5.5)
    with pytest.raises(InputError, match=r"3 colour images in .*color but 2 depth images in .*depth.*folder\.association"):
        list(iter_folder_frames(src, opts))
    (src / "rgbd.match").write_text("depth/0.png color/0.png\ndepth/1.png color/2.png\n")
    frames = list(iter_folder_frames(src, opts))
    assert [f.rgb_path.name for f in frames] == ["0.png", "2.png"]
    (src / "pose.txt").write_text("0 0 0 0 0 0 1\n")
    with pytest.raises(InputError, match=r"2 frames in the association file rgbd.match but 1 poses in .*pose.txt"):
        list(iter_folder_frames(src, opts))
    (src / "rgbd.match").unlink()
    _write_depth(src / "depth" / "2.png", 1000)
    with pytest.raises(InputError, match=r"3 colour/depth image pairs in color and depth but 1 poses in .*pose.txt"):
        list(iter_folder_frames(src, opts))


def test_bad_inputs_name_the_file(tmp_path: Path) -> None:
    assert detect_folder_layout(tmp_path) is None
    with pytest.raises(InputError, match="neither a TUM folder"):
        list(iter_folder_frames(tmp_path))
    src = tmp_path / "f"
    _write_rgb(src / "rgb" / "0.png")
    _write_depth(src / "depth" / "0.png", 1000)
    with pytest.raises(InputError, match="no pose file"):
        list(iter_folder_frames(src))
    (src / "pose.txt").write_text("0 0 0 1\n")
    with pytest.raises(InputError, match=r"pose.txt: cannot tell the pose format"):
        list(iter_folder_frames(src))
    with pytest.raises(InputError, match=r"pose.txt:1: expected 7 numbers"):
        list(iter_folder_frames(src, FolderOptions(pose_format="xyzquat")))
    with pytest.raises(InputError, match="pose format 'bogus' unknown"):
        list(iter_folder_frames(src, FolderOptions(pose_format="bogus")))


def test_intrinsics_files(tmp_path: Path) -> None:
    o3d = {"width": 16, "height": 12, "intrinsic_matrix": [10.0, 0, 0, 0, 11.0, 0, 7.5, 5.5, 1]}
    (tmp_path / "camera_intrinsic.json").write_text(json.dumps(o3d))
    intr = read_folder_intrinsics(tmp_path, FolderOptions(), 16, 12)
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == (10.0, 11.0, 7.5, 5.5)
    with pytest.raises(InputError, match="intrinsics are for 16x12 images but the colour images are 32x24"):
        read_folder_intrinsics(tmp_path, FolderOptions(), 32, 24)
    (tmp_path / "K.txt").write_text("10 0 7.5\n0 11 5.5\n0 0 1\n")
    intr = read_folder_intrinsics(tmp_path, FolderOptions(intrinsics_file="K.txt"), 16, 12)
    assert (intr.fx, intr.cy) == (10.0, 5.5)
    with pytest.raises(InputError, match="principal point"):
        read_folder_intrinsics(tmp_path, FolderOptions(intrinsics_file="K.txt"), 4, 3)
    with pytest.raises(InputError, match="all four"):
        read_folder_intrinsics(tmp_path, FolderOptions(fx=1.0), 16, 12)


def test_decode_depth_encodings() -> None:
    mm = np.array([[0, 1000, 2500]], np.uint16)
    rotated = ((mm.astype(np.uint32) << 3) | (mm.astype(np.uint32) >> 13)) & 0xFFFF  # inverse of SUN's rotation
    np.testing.assert_allclose(decode_depth(rotated.astype(np.uint16), "sun-rotated"), [[0, 1.0, 2.5]])
    disp = np.array([[500, 1091, 1092]], np.uint16).byteswap()
    np.testing.assert_allclose(decode_depth(disp, "nyu-disparity"), [[351.3 / 592.5, 351.3 / 1.5, 0]], rtol=1e-6)
    np.testing.assert_allclose(decode_depth(mm, "scaled", 5000.0), [[0, 0.2, 0.5]])
    np.testing.assert_allclose(decode_depth(np.array([[1.5, np.nan]], np.float32)), [[1.5, 0]])


def test_read_intrinsics_file_for_logs(tmp_path: Path) -> None:
    (tmp_path / "cam.json").write_text(json.dumps({"fx": 10, "fy": 11, "cx": 7.5, "cy": 5.5, "width": 16, "height": 12}))
    intr = read_intrinsics_file(tmp_path / "cam.json")
    assert (intr.width, intr.height, intr.fy) == (16, 12, 11.0)
    (tmp_path / "K.txt").write_text("10 0 7.5 0 11 5.5 0 0 1\n")
    with pytest.raises(InputError, match="gives no image size; pass `width` and `height`"):
        read_intrinsics_file(tmp_path / "K.txt")
    assert read_intrinsics_file(tmp_path / "K.txt", 16, 12).cx == 7.5


def test_stats_serialise_without_accumulators(tmp_path: Path) -> None:
    import dataclasses

    stats = IngestStats()
    stats.add_frame(0, np.eye(4), np.full((4, 4), 2.0, np.float32), episode="a")
    stats.add_frame(10, se3.make_transform(np.eye(3), [3.0, 4.0, 0.0]), np.full((4, 4), 1.0, np.float32), episode="a")
    stats.drop("no pose", 2)
    stats.finish()
    json.dumps({f.name: getattr(stats, f.name) for f in dataclasses.fields(stats)})  # what to_jsonable sees
    d = stats.to_dict()
    assert d["written"] == 2 and d["path_length_m"] == 5.0 and d["dropped"] == {"no pose": 2}
    assert d["depth_median_m"] == 1.0 and d["depth_max_m"] == 2.0
    json.dumps(d)


def test_forced_tum_layout_needs_lists(tmp_path: Path) -> None:
    _write_rgb(tmp_path / "rgb" / "0.png")
    _write_depth(tmp_path / "depth" / "0.png", 1000)
    with pytest.raises(InputError, match="not a TUM RGB-D folder"):
        list(iter_folder_frames(tmp_path, FolderOptions(layout="tum")))
