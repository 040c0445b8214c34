"""Dataset writer/reader: round trip of every field, atomicity, overwrite protection."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io.dataset import Dataset, DatasetWriter

INTR = Intrinsics(100.0, 101.0, 15.5, 11.5, 32, 24)


def _write(root, n=3, **kw):
    rng = np.random.default_rng(0)
    frames = []
    with DatasetWriter(root, rgb_format="png", **kw) as w:
        w.add_camera("cam0", INTR)
        for i in range(n):
            rgb = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
            depth = rng.uniform(0.3, 8.0, (24, 32)).astype(np.float32)
            depth[0, :4] = [0, np.nan, -1, 70.0]  # invalid / out of range -> 0
            T = np.eye(4)
            T[:3, 3] = [i, 2 * i, 0.5]
            w.add_frame(rgb=rgb, depth_m=depth, T_world_cam=T, stamp_ns=10**18 + i, camera="cam0", episode=f"ep{i // 2}")
            frames.append((rgb, depth, T))
    return frames


def test_round_trip_values(tmp_path):
    frames = _write(tmp_path / "ds")
    ds = Dataset(tmp_path / "ds")
    assert len(ds) == 3 and ds.episodes == ["ep0", "ep1"] and ds.cameras["cam0"] == INTR
    for i, (rgb, depth, T) in enumerate(frames):
        f = ds[i]
        np.testing.assert_array_equal(f.rgb, rgb)
        expect = np.where(np.isfinite(depth) & (depth > 0) & (depth <= 65.535), np.rint(depth * 1000) / 1000, 0)
        np.testing.assert_allclose(f.depth, expect, atol=1e-6)
        assert f.depth.dtype == np.float32 and not np.isnan(f.depth).any()
        np.testing.assert_array_equal(f.T_world_cam, T)
        assert f.stamp_ns == 10**18 + i
    assert [f.index for f in ds.iter_frames(rgb=False, depth=False)] == [0, 1, 2]
    meta = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert meta["frame_count"] == 3 and meta["created_by"].startswith("lookaround ")


def test_crash_leaves_nothing_and_output_is_protected(tmp_path):
    with pytest.raises(RuntimeError):
        with DatasetWriter(tmp_path / "ds") as w:
            w.add_camera("cam0", INTR)
            w.add_frame(rgb=np.zeros((24, 32, 3), np.uint8), depth_m=np.ones((24, 32)), T_world_cam=np.eye(4),
                        stamp_ns=0, camera="cam0", episode="e")
            raise RuntimeError("boom")
    assert not (tmp_path / "ds").exists() and not list(tmp_path.iterdir())
    _write(tmp_path / "ds")
    with pytest.raises(OutputExistsError):
        DatasetWriter(tmp_path / "ds")
    _write(tmp_path / "ds", n=2, overwrite=True)
    assert len(Dataset(tmp_path / "ds")) == 2


def test_stale_partial_of_a_killed_writer_is_removed(tmp_path):
    stale = tmp_path / ".ds.partial-999999999"
    stale.mkdir()
    alive = tmp_path / f".ds.partial-{os.getppid()}"
    alive.mkdir()
    _write(tmp_path / "ds")
    assert not stale.exists() and alive.exists()


def test_incomplete_folder_is_not_a_dataset(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "frames.jsonl").write_text("")
    with pytest.raises(InputError, match="interrupted"):
        Dataset(tmp_path / "x")
