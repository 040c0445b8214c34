"""View support and floor clearance: the map keeps what the detector agrees on across views."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.detection.sources import open_source
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.labeling import LabelConfig, run_label
from lookaround_cli.labeling.support import ViewSupport
from lookaround_cli.labeling.synthetic import write_box_dataset

NOART = LabelConfig(artefacts=False)
FAKE_FRAME = 3


def test_view_support_counts_by_hand() -> None:
    s = ViewSupport(3, iou=0.3)
    # frame 1: instance 0 matches a detection exactly, instance 1 has none near it
    s.add_frame(np.array([0, 1]), np.array([[0, 0, 10, 10], [50, 50, 10, 10]], float), np.array([[0, 0, 10, 10]], float))
    # frame 2: instance 0 overlaps a detection with IoU 25 / 175 = 0.14 < 0.3; instance 1 with 50 / 150 = 0.33
    s.add_frame(np.array([0, 1]), np.array([[0, 0, 10, 10], [50, 50, 10, 10]], float),
                np.array([[5, 5, 10, 10], [55, 50, 10, 10]], float))
    # frame 3: no detections at all
    s.add_frame(np.array([1]), np.array([[50, 50, 10, 10]], float), np.zeros((0, 4)))
    assert s.views.tolist() == [2, 3, 0] and s.supported.tolist() == [1, 1, 0]
    np.testing.assert_allclose(s.ratio(), [0.5, 1 / 3, 0.0])
    assert s.keep(0.4).tolist() == [True, False, True]  # never projected: kept (it labels nothing)


@pytest.fixture(scope="module")
def box_ds(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("support") / "ds"
    write_box_dataset(root, episodes=1, frames=16, width=320, height=240, seed=0)
    return root


def _floor_window(ds: Dataset, gt_source, i: int, side: int = 40, lowest_x: bool = False) -> tuple[int, int]:
    """Top-left (y, x) of a side x side window of frame i that sees only the floor, away from objects:
    the middle one of them, or the one whose centre has the lowest world x (its instance then comes
    first in the map's instance order, and some frames of the orbit do not see it)."""
    depth = ds.load_depth(i)
    intr = ds.intrinsics(i)
    T = ds.records[i].T_world_cam
    v, u = np.mgrid[0:intr.height, 0:intr.width]
    ray_z = T[2, 0] * (u - intr.cx) / intr.fx + T[2, 1] * (v - intr.cy) / intr.fy + T[2, 2]
    z = T[2, 3] + ray_z * depth
    objects = gt_source.get(i, depth).masks.any(axis=0)
    floor = (depth > 0) & (np.abs(z) < 0.02) & ~objects
    ok = np.ones((intr.height - side, intr.width - side), bool)
    for dy in range(0, side, 4):  # every window row and column sampled every 4 px is floor
        for dx in range(0, side, 4):
            ok &= floor[dy:dy + intr.height - side, dx:dx + intr.width - side]
    ys, xs = np.nonzero(ok)
    assert ys.size, "no floor window in the frame"
    if lowest_x:
        cy, cx = ys + side // 2, xs + side // 2
        k = int(np.argmin(T[0, 3] + (T[0, 0] * (cx - intr.cx) / intr.fx + T[0, 1] * (cy - intr.cy) / intr.fy
                                     + T[0, 2]) * depth[cy, cx]))
    else:
        k = ys.size // 2
    return int(ys[k]), int(xs[k])


class WithFakeOnFloor:
    """Ground-truth detections plus one false 'bed' detection on a floor patch in one frame."""

    def __init__(self, ds: Dataset, lowest_x: bool = False) -> None:
        self.base = open_source(ds, "gt", None)
        self.name = "gt-fake"
        self.class_names = self.base.class_names
        self.window = _floor_window(ds, self.base, FAKE_FRAME, lowest_x=lowest_x)

    def get(self, i: int, depth=None) -> FrameDetections:
        d = self.base.get(i, depth)
        if i != FAKE_FRAME:
            return d
        m = np.zeros((1,) + d.masks.shape[1:], bool)
        y, x = self.window
        m[0, y:y + 40, x:x + 40] = True
        p = np.zeros((1, d.class_probs.shape[1]), np.float32)
        p[0, 3] = 0.9
        p[0, 0] = 0.1
        return FrameDetections(np.concatenate([d.masks, m]), np.concatenate([d.class_probs, p]),
                               np.concatenate([d.scores, [0.9]]).astype(d.scores.dtype),
                               np.concatenate([d.labels, [3]]).astype(d.labels.dtype))

    def describe(self) -> dict:
        return {"name": self.name}


def _boxes(coco: dict) -> list[tuple]:
    return sorted((a["image_id"], a["category_id"], tuple(round(x, 3) for x in a["bbox"])) for a in coco["annotations"])


def test_one_off_false_detection_is_dropped_by_view_support(box_ds: Path, tmp_path: Path) -> None:
    ds = Dataset(box_ds)
    src = WithFakeOnFloor(ds)
    clean = run_label(ds, "gt", tmp_path / "clean.json", dataclasses.replace(NOART, floor_clearance=None))
    paper = run_label(ds, src, tmp_path / "paper.json", dataclasses.replace(NOART, floor_clearance=None, min_view_support=None))
    ours = run_label(ds, src, tmp_path / "ours.json", dataclasses.replace(NOART, floor_clearance=None))
    n_true = len(clean.groups[0].instances)
    # the paper's map: the one detection becomes an instance that labels many frames
    assert len(paper.groups[0].instances) == n_true + 1
    # (the true objects' labels are the same as without the fake: a floor patch hides nothing)
    assert len(paper.coco["annotations"]) - len(clean.coco["annotations"]) >= 4, \
        "the false instance should project into several frames besides its own"
    # with view support it is dropped (seen with a detection in 1 of its frames), the true objects stay
    assert len(ours.groups[0].instances) == n_true
    assert _boxes(ours.coco) == _boxes(clean.coco)
    assert any("1 instance(s) dropped" in n for n in ours.summary.notes)
    assert ours.groups[0].view_support is not None and (ours.groups[0].view_support >= 0.3).all()


def test_floor_clearance_removes_floor_voxels(box_ds: Path, tmp_path: Path) -> None:
    ds = Dataset(box_ds)
    src = WithFakeOnFloor(ds)
    keep_floor = run_label(ds, src, tmp_path / "a.json", dataclasses.replace(NOART, floor_clearance=None, min_view_support=None))
    no_floor = run_label(ds, src, tmp_path / "b.json", dataclasses.replace(NOART, min_view_support=None))
    g = no_floor.groups[0]
    assert abs(g.floor_z) < 0.03  # the scene's floor is z = 0
    low = keep_floor.groups[0].instances
    assert (low.voxel_centres()[:, 2] < 0.1).any()
    # every voxel left lies at least floor_clearance above the floor; the floor patch is no instance
    assert (g.instances.voxel_centres()[:, 2] >= g.floor_z + 0.1).all()
    assert len(g.instances) == len(low) - 1


def test_floor_height_from_dataset_metadata(box_ds: Path, tmp_path: Path) -> None:
    import json
    import shutil

    root = tmp_path / "ds"
    shutil.copytree(box_ds, root)
    meta = json.loads((root / "dataset.json").read_text())
    meta["floor_z"] = 0.3  # a raised floor: the lowest 0.4 m of every box are not object voxels
    (root / "dataset.json").write_text(json.dumps(meta))
    res = run_label(Dataset(root), "gt", tmp_path / "c.json", NOART)
    g = res.groups[0]
    assert g.floor_z == 0.3
    assert (g.instances.voxel_centres()[:, 2] >= 0.4).all()


def test_second_projection_is_skipped_only_where_nothing_dropped_can_show(box_ds: Path, tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    import lookaround_cli.labeling.pipeline as pipeline

    ds = Dataset(box_ds)
    src = WithFakeOnFloor(ds, lowest_x=True)
    cfg = dataclasses.replace(NOART, floor_clearance=None)
    calls = {"n": 0}
    real_project = pipeline.project_frame

    def counting(*a, **k):
        calls["n"] += 1
        return real_project(*a, **k)

    monkeypatch.setattr(pipeline, "project_frame", counting)
    fast = run_label(ds, src, tmp_path / "fast.json", cfg)
    n_fast = calls["n"]
    # the reference: every frame projected again after the drop
    monkeypatch.setattr(pipeline, "_dropped_touch", lambda proj, gone: True)
    calls["n"] = 0
    slow = run_label(ds, src, tmp_path / "slow.json", cfg)
    assert calls["n"] == 2 * len(ds)
    # the frames that cannot see the dropped patch kept their first projection (renumbered)
    assert len(ds) < n_fast < 2 * len(ds)
    assert fast.coco["annotations"] == slow.coco["annotations"]
    # nothing dropped: every frame is projected once
    calls["n"] = 0
    monkeypatch.undo()
    monkeypatch.setattr(pipeline, "project_frame", counting)
    run_label(ds, "gt", tmp_path / "once.json", cfg)
    assert calls["n"] == len(ds)


def test_instances_in_view_is_conservative() -> None:
    from lookaround_cli.geometry.camera import Intrinsics
    from lookaround_cli.labeling.projection import instances_in_view
    from lookaround_cli.mapping.instances import Instances

    intr = Intrinsics.from_hfov(np.deg2rad(90.0), 100, 100)  # optical frame: z forward, x right
    boxes = np.array([[[-0.1, -0.1, 2.0], [0.1, 0.1, 2.2]],     # straight ahead
                      [[-0.1, -0.1, -2.2], [0.1, 0.1, -2.0]],   # behind
                      [[3.0, -0.1, 2.0], [3.2, 0.1, 2.2]],      # right of the 90 deg view (x > z)
                      [[2.3, -0.1, 2.0], [2.4, 0.1, 2.2]]])     # just outside: 0.15 m of margin reach it
    inst = Instances.empty(7, 0.05)
    inst = dataclasses.replace(inst, classes=np.ones(4, np.int64), aabb_min=boxes[:, 0], aabb_max=boxes[:, 1])
    assert instances_in_view(inst, intr, np.eye(4)).tolist() == [True, False, False, False]
    assert instances_in_view(inst, intr, np.eye(4), margin=0.15).tolist() == [True, False, False, True]
