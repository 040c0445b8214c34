"""Folder ingest registries: a toy pose format added with one function and one registry entry."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import pytest

from lookaround_cli.errors import InputError
from lookaround_cli.geometry import se3
from lookaround_cli.io.dataset import Dataset, DatasetWriter
from lookaround_cli.io.folder import (
    LAYOUTS,
    POSE_FORMATS,
    FolderOptions,
    PoseFormat,
    PoseSamples,
    detect_folder_layout,
    ingest_folder,
    iter_folder_frames,
    pose_format_choices,
)
from lookaround_cli.io.folder.files import data_lines, floats

W, H = 16, 12
FX = dict(fx=10.0, fy=10.0, cx=7.5, cy=5.5)
TOY = [(0.0, 0.0, 0.0), (1.0, 0.5, 90.0), (2.0, -1.0, 180.0)]  # x (m), y (m), yaw about the world z axis (deg)


def read_yaw(path: Path, frame_names: Sequence[str] = ()) -> PoseSamples:
    """Toy format: one ``x y yaw_deg`` line per frame, the camera at height 0 looking along its yaw."""
    poses = []
    for n, tok in data_lines(path):
        x, y, yaw = floats(tok, path, n, 3)
        c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
        poses.append(se3.make_transform(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), [x, y, 0.0]))
    return PoseSamples(poses)


TOY_FORMAT = PoseFormat("toy-yaw", read_yaw, by_name=lambda p: p.suffix == ".yaw")


@pytest.fixture
def toy_registered(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(POSE_FORMATS, TOY_FORMAT.name, TOY_FORMAT)  # the one registry line, undone after the test


def _toy_folder(root: Path) -> Path:
    for i in range(len(TOY)):
        (root / "rgb").mkdir(parents=True, exist_ok=True)
        (root / "depth").mkdir(exist_ok=True)
        assert cv2.imwrite(str(root / "rgb" / f"{i}.png"), np.full((H, W, 3), 40 * i, np.uint8))
        assert cv2.imwrite(str(root / "depth" / f"{i}.png"), np.full((H, W), 1000 + i, np.uint16))
    (root / "cam.yaw").write_text("# x y yaw\n" + "".join(f"{x} {y} {yaw}\n" for x, y, yaw in TOY))
    return root


def _expected(i: int) -> np.ndarray:
    x, y, yaw = TOY[i]
    T = np.eye(4)
    T[:2, :2] = [[np.cos(np.radians(yaw)), -np.sin(np.radians(yaw))], [np.sin(np.radians(yaw)), np.cos(np.radians(yaw))]]
    T[:2, 3] = x, y
    return T


def test_toy_pose_format_ingests_with_the_right_poses(tmp_path: Path, toy_registered: None) -> None:
    src = _toy_folder(tmp_path / "toy")
    assert "toy-yaw" in pose_format_choices()
    with DatasetWriter(tmp_path / "ds") as w:
        stats = ingest_folder(src, w, FolderOptions(pose_file="cam.yaw", **FX), episode="ep")
    ds = Dataset(tmp_path / "ds")
    assert stats.written == len(ds) == 3 and not stats.dropped
    for i in range(3):
        np.testing.assert_allclose(ds.poses()[i], _expected(i), atol=1e-12)
    np.testing.assert_allclose(ds.poses()[1][:3, 0], [0.0, 1.0, 0.0], atol=1e-12)  # yaw 90 deg: camera x along world y
    src_meta = ds.meta["source"]["inputs"][0]
    assert (src_meta["pose_format"], src_meta["poses"]) == ("toy-yaw", "cam.yaw")  # recognised by its name rule
    np.testing.assert_allclose(ds.load_depth(2), 1.002, atol=1e-6)


def test_toy_pose_format_gets_the_shared_conventions_and_checks(tmp_path: Path, toy_registered: None) -> None:
    src = _toy_folder(tmp_path / "toy")
    gl = list(iter_folder_frames(src, FolderOptions(pose_file="cam.yaw", pose_format="toy-yaw", pose_convention="gl", **FX)))
    np.testing.assert_allclose(gl[1].T_world_cam, _expected(1) @ np.diag([1.0, -1.0, -1.0, 1.0]), atol=1e-12)
    inv = list(iter_folder_frames(src, FolderOptions(pose_file="cam.yaw", invert_poses=True, **FX)))
    np.testing.assert_allclose(inv[2].T_world_cam @ _expected(2), np.eye(4), atol=1e-12)
    (src / "cam.yaw").write_text("0 0 0\n1 0 0\n")  # one pose short: the common count check names both counts
    with pytest.raises(InputError, match=r"3 colour/depth image pairs in rgb and depth but 2 poses in .*cam.yaw"):
        list(iter_folder_frames(src, FolderOptions(pose_file="cam.yaw", **FX)))


def test_unregistered_format_is_refused(tmp_path: Path) -> None:
    src = _toy_folder(tmp_path / "toy")
    assert "toy-yaw" not in POSE_FORMATS
    with pytest.raises(InputError, match="pose format 'toy-yaw' unknown; use one of auto, open3d-log, tum"):
        FolderOptions(pose_format="toy-yaw").validate()
    with pytest.raises(InputError, match=r"cam.yaw: cannot tell the pose format \(lines of \[3\] numbers\)"):
        list(iter_folder_frames(src, FolderOptions(pose_file="cam.yaw", **FX)))


def test_layout_registry_detects_in_order(tmp_path: Path) -> None:
    src = _toy_folder(tmp_path / "toy")
    assert detect_folder_layout(src) == "posed-folder"
    (src / "rgb.txt").write_text("")
    (src / "depth.txt").write_text("")
    assert list(LAYOUTS)[0] == "tum" and detect_folder_layout(src) == "tum"  # a TUM folder also has rgb/ and depth/
    assert (LAYOUTS["tum"].depth_scale, LAYOUTS["posed-folder"].depth_scale) == (5000.0, 1000.0)


def test_a_pose_format_given_the_wrong_kind_of_path_is_a_clear_error(tmp_path: Path) -> None:
    src = _toy_folder(tmp_path / "toy")
    (src / "poses").mkdir()
    (src / "poses" / "0.txt").write_text(" ".join(map(str, np.eye(4).ravel())))
    with pytest.raises(InputError, match=r"cam.yaw: pose format matrix-folder reads a folder of poses but this is a file"):
        list(iter_folder_frames(src, FolderOptions(pose_file="cam.yaw", pose_format="matrix-folder", **FX)))
    with pytest.raises(InputError, match=r"poses: pose format kitti reads a file of poses but this is a folder"):
        list(iter_folder_frames(src, FolderOptions(pose_file="poses", pose_format="kitti", **FX)))
