"""Pose/depth consistency figure (``--check-poses``) on real folders and a synthetic scene."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lookaround_cli.geometry import se3
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.geometry.consistency import check_pose_consistency
from lookaround_cli.io.dataset import Dataset, DatasetWriter
from lookaround_cli.io.folder import FolderOptions, ingest_folder

PRIMESENSE = dict(fx=525.0, fy=525.0, cx=319.5, cy=239.5)
SLAMBOOK = dict(fx=518.0, fy=519.0, cx=325.5, cy=253.5)


def _ingest(src: Path, out: Path, opts: FolderOptions, **kw) -> Dataset:
    with DatasetWriter(out) as w:
        ingest_folder(src, w, opts, episode=src.name, **kw)
    return Dataset(out)


def test_livingroom_poses_agree(shared_data: Path, tmp_path: Path) -> None:
    # Every 5th frame of the first 81: gap 2 = 10 source frames apart, gap 4 = 20 apart.
    ds = _ingest(shared_data / "open3d_livingroom", tmp_path / "ds", FolderOptions(), stride=5, end=81)
    for gap in (2, 4):
        c = check_pose_consistency(ds, n_pairs=6, gap=gap, tol_m=0.02)
        print(f"livingroom frames {gap * 5} apart: {[round(f, 3) for f in c.fractions]} median {c.median:.3f}")
        assert c.status == "good" and c.median > 0.85
        assert min(c.fractions) > 0.8 and c.alternatives == {}
    inv = _ingest(shared_data / "open3d_livingroom", tmp_path / "inv", FolderOptions(invert_poses=True), stride=5, end=81)
    bad = check_pose_consistency(inv, n_pairs=6, gap=2, tol_m=0.02)
    print(f"livingroom inverted: median {bad.median:.3f}, alternatives {bad.alternatives}")
    assert bad.median < 0.3 and bad.status == "bad"
    assert bad.alternatives["inverted"] > 0.85
    assert "world-to-camera" in bad.verdict


def test_open3d_rgbd_poses_agree_and_gl_is_caught(shared_data: Path, tmp_path: Path) -> None:
    src = shared_data / "open3d_rgbd"
    c = check_pose_consistency(_ingest(src, tmp_path / "ds", FolderOptions(**PRIMESENSE)), tol_m=0.02)
    print(f"open3d_rgbd: {[round(f, 3) for f in c.fractions]} median {c.median:.3f} (gap {c.gap})")
    assert c.status == "good" and c.median > 0.85
    gl = check_pose_consistency(_ingest(src, tmp_path / "gl", FolderOptions(pose_convention="gl", **PRIMESENSE)))
    print(f"open3d_rgbd read as OpenGL: median {gl.median:.3f}, alternatives {gl.alternatives}")
    # Consecutive frames move little, so even wrong axes keep some agreement; the alternative stands out.
    assert gl.median < c.median - 0.2 and gl.alternatives["gl"] > 0.85 and gl.status == "bad"
    assert "OpenGL" in gl.verdict


def test_slambook2_real_sensor(shared_data: Path, tmp_path: Path) -> None:
    src = shared_data / "slambook2_rgbd"
    c = check_pose_consistency(_ingest(src, tmp_path / "ds", FolderOptions(**SLAMBOOK)), gap=1, tol_m=0.03)
    print(f"slambook2: {[round(f, 3) for f in c.fractions]} median {c.median:.3f}, alternatives {c.alternatives}")
    # README: 19-63 % within 3 cm frame to frame (real Kinect noise, small overlap).
    assert 0.15 < min(c.fractions) and max(c.fractions) < 0.75
    assert c.status == "fair"
    assert max(c.alternatives.values()) < c.median / 2.5  # the right convention stands out (measured 0.58 vs 0.20)
    inv = check_pose_consistency(_ingest(src, tmp_path / "inv", FolderOptions(invert_poses=True, **SLAMBOOK)),
                                 gap=1, tol_m=0.03)
    assert inv.median < c.median / 3 and inv.status == "bad" and "world-to-camera" in inv.verdict


# ---------------------------------------------------------------------------------------------
# synthetic: a tilted plane z = 2 + 0.5 x seen by two cameras


def _plane_depth(T_world_cam: np.ndarray, intr: Intrinsics) -> np.ndarray:
    v, u = np.mgrid[0:intr.height, 0:intr.width].astype(np.float64)
    d_cam = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1)
    d = d_cam @ T_world_cam[:3, :3].T
    o = T_world_cam[:3, 3]
    s = (2.0 - (o[2] - 0.5 * o[0])) / (d[..., 2] - 0.5 * d[..., 0])  # ray parameter = depth (d_cam.z = 1)
    return np.where(s > 0, s, 0).astype(np.float32)


def _plane_dataset(root: Path, poses: list[np.ndarray], stored: list[np.ndarray] | None = None) -> Dataset:
    """Depth rendered from ``poses``; ``stored`` (default the same) written as the dataset's poses."""
    # 1 cm pixels at 2 m keep nearest-pixel lookup errors on the tilted plane under 3 mm.
    intr = Intrinsics(200.0, 200.0, 79.5, 59.5, 160, 120)
    with DatasetWriter(root) as w:
        w.add_camera("cam", intr)
        for k, (T, T_file) in enumerate(zip(poses, stored or poses)):
            w.add_frame(rgb=np.zeros((120, 160, 3), np.uint8), depth_m=_plane_depth(T, intr), T_world_cam=T_file,
                        stamp_ns=k * 10**8, camera="cam", episode="a")
    return Dataset(root)


def test_synthetic_plane(tmp_path: Path) -> None:
    poses = [se3.make_transform(Rotation.from_euler("y", 4 * k, degrees=True).as_matrix(), [0.1 * k, 0.02 * k, 0.05 * k])
             for k in range(4)]
    ds = _plane_dataset(tmp_path / "ds", poses)
    c = check_pose_consistency(ds, gap=1, tol_m=0.01)
    assert c.gap == 1 and len(c.pairs) == 3 and c.status == "good"
    assert c.median > 0.97
    wrong = _plane_dataset(tmp_path / "wrong", poses, [se3.invert(T) for T in poses])
    w = check_pose_consistency(wrong, gap=1, tol_m=0.01)
    assert w.median < 0.5 and w.alternatives["inverted"] > 0.97


def test_too_few_frames(tmp_path: Path) -> None:
    ds = _plane_dataset(tmp_path / "one", [np.eye(4)])
    c = check_pose_consistency(ds)
    assert c.pairs == [] and c.status == "unknown" and "not enough frames" in c.verdict
    assert check_pose_consistency(_plane_dataset(tmp_path / "two", [np.eye(4)] * 2)).to_dict()["median"] == pytest.approx(1.0)
