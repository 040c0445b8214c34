"""Dataset summary and warnings for ``lookaround info``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rich.console import Console
from scipy.spatial.transform import Rotation

from lookaround_cli.geometry import se3
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io.dataset import Dataset, DatasetWriter
from lookaround_cli.io.dataset_info import dataset_warnings, format_dataset_summary, summarize_dataset
from lookaround_cli.io.folder import FolderOptions, ingest_folder

INTR = Intrinsics(10.0, 10.0, 7.5, 5.5, 16, 12)


def _dataset(root: Path, n: int = 6, depth_m: float = 2.0, poses: list[np.ndarray] | None = None,
             stamps_s: list[float] | None = None, episodes: list[str] | None = None) -> Dataset:
    """Tiny dataset: camera moving 0.1 m along x and turning 5 deg about y per frame, at 10 Hz."""
    if poses is None:
        poses = [se3.make_transform(Rotation.from_euler("y", 5 * k, degrees=True).as_matrix(), [0.1 * k, 0, 0])
                 for k in range(n)]
    stamps_s = stamps_s if stamps_s is not None else [0.1 * k for k in range(n)]
    episodes = episodes or ["a"] * n
    depth = np.full((INTR.height, INTR.width), depth_m, np.float32)
    depth[0, :4] = 0  # a few invalid pixels
    with DatasetWriter(root) as w:
        w.add_camera("cam", INTR)
        for T, t, e in zip(poses, stamps_s, episodes):
            w.add_frame(rgb=np.zeros((12, 16, 3), np.uint8), depth_m=depth, T_world_cam=T,
                        stamp_ns=int(round(t * 1e9)), camera="cam", episode=e)
    return Dataset(root)


def test_summary_of_a_clean_dataset(tmp_path: Path) -> None:
    s = summarize_dataset(_dataset(tmp_path / "ds"))
    assert s["frames"] == 6 and s["episodes"] == {"a": 6} and s["cameras"]["cam"]["fx"] == 10.0
    assert s["time"]["duration_s"] == pytest.approx(0.5)
    assert s["time"]["median_interval_s"] == pytest.approx(0.1)
    assert s["trajectory"]["length_m"] == pytest.approx(0.5)
    assert s["trajectory"]["rotation_deg"] == pytest.approx(25.0, abs=1e-6)
    assert s["trajectory"]["extent_m"] == pytest.approx([0.5, 0.0, 0.0])
    assert s["depth"]["median_m"] == pytest.approx(2.0) and s["depth"]["valid_share"] > 0.9
    assert dataset_warnings(s) == []
    console = Console(record=True, width=120)
    console.print(format_dataset_summary(s))
    text = console.export_text()
    assert "frames" in text and "0.50 m, 25 deg turned" in text and "warning" not in text


@pytest.mark.parametrize(("depth_m", "expect"), [
    (60.0, "off by 1000x"),
    (0.002, "metres read as millimetres"),
    (10.0, "TUM uses 5000"),
    (0.0, "depth over 65.5 m is stored as invalid"),
])
def test_depth_scale_warnings(tmp_path: Path, depth_m: float, expect: str) -> None:
    warnings = dataset_warnings(summarize_dataset(_dataset(tmp_path / "ds", n=3, depth_m=depth_m)))
    assert any(expect in w for w in warnings), warnings


def test_static_poses_warning(tmp_path: Path) -> None:
    warnings = dataset_warnings(summarize_dataset(_dataset(tmp_path / "ds", poses=[np.eye(4)] * 4)))
    assert any("poses are identical" in w for w in warnings)


def test_time_gap_and_backwards_warnings(tmp_path: Path) -> None:
    s = summarize_dataset(_dataset(tmp_path / "gap", stamps_s=[0.0, 0.1, 0.2, 5.0, 5.1, 5.2]))
    assert s["time"]["gaps"] == [{"frame": 3, "gap_s": pytest.approx(4.8)}]
    assert any("largest 4.8 s before frame 3" in w for w in dataset_warnings(s))
    s = summarize_dataset(_dataset(tmp_path / "back", stamps_s=[0.0, 0.1, 0.2, 0.15, 0.3, 0.3]))
    warnings = dataset_warnings(s)
    assert any("go backwards 1 time (first at frame 3)" in w for w in warnings)
    assert any("1 frame repeats the previous frame's stamp" in w for w in warnings)


def test_episode_boundaries_are_not_gaps(tmp_path: Path) -> None:
    # Two episodes whose clocks both start at 0: neither a backward step nor a gap, and no path jump.
    s = summarize_dataset(_dataset(tmp_path / "ds", stamps_s=[0.0, 0.1, 0.2, 0.0, 0.1, 0.2],
                                   episodes=["a"] * 3 + ["b"] * 3))
    assert s["episodes"] == {"a": 3, "b": 3} and dataset_warnings(s) == []
    assert s["trajectory"]["length_m"] == pytest.approx(0.4)


def test_non_orthonormal_rotation_warning(tmp_path: Path) -> None:
    poses = [np.eye(4) for _ in range(3)]
    poses[1] = se3.make_transform(np.eye(3) * 1.01, [0.1, 0, 0])
    s = summarize_dataset(_dataset(tmp_path / "ds", poses=poses))
    assert s["trajectory"]["non_orthonormal"] == 1
    warnings = dataset_warnings(s)
    assert any("1 pose has a rotation that is not orthonormal" in w for w in warnings)
    console = Console(record=True, width=200)
    console.print(format_dataset_summary(s, warnings))
    assert "not orthonormal" in console.export_text()


def test_livingroom_summary(shared_data: Path, tmp_path: Path) -> None:
    with DatasetWriter(tmp_path / "ds") as w:
        ingest_folder(shared_data / "open3d_livingroom", w, FolderOptions(), episode="livingroom", stride=20)
    s = summarize_dataset(Dataset(tmp_path / "ds"), depth_frames=5)
    assert s["frames"] == 11 and s["depth"]["sampled_frames"] == 5
    assert 1.0 < s["depth"]["median_m"] < 2.5 and s["depth"]["valid_share"] > 0.9
    assert s["trajectory"]["length_m"] > 1.0 and s["trajectory"]["non_orthonormal"] == 0
    assert dataset_warnings(s) == []
