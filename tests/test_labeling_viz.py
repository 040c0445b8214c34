"""Artefacts of labelling: PLY point clouds, top-down PNGs, side-by-side overlays."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from lookaround_cli.core.detections import FrameDetections, boxes_from_masks
from lookaround_cli.viz.colors import class_colors, instance_colors, scalar_colors
from lookaround_cli.viz.maps import save_occupancy_png, save_topdown_png
from lookaround_cli.viz.overlay import save_png, side_by_side
from lookaround_cli.viz.ply import write_point_ply


def test_ply_round_trip_open3d_and_own_reader(tmp_path: Path) -> None:
    pts = np.random.default_rng(0).normal(size=(50, 3))
    cols = class_colors(np.arange(50) % 7)
    p = write_point_ply(tmp_path / "a.ply", pts, cols, {"instance": np.arange(50), "entropy": np.linspace(0, 1, 50)})
    import open3d as o3d

    pc = o3d.io.read_point_cloud(str(p))
    np.testing.assert_allclose(np.asarray(pc.points), pts, atol=1e-6)
    np.testing.assert_allclose(np.asarray(pc.colors) * 255, cols, atol=0.51)
    head = p.read_bytes()[:400].decode("ascii", "ignore")
    assert "property int instance" in head and "property float entropy" in head


def test_colours() -> None:
    assert np.array_equal(class_colors(np.array([0])), [[128, 128, 128]])
    ic = instance_colors(np.arange(20))
    assert len({tuple(c) for c in ic}) == 20
    sc = scalar_colors(np.array([0.0, 0.5, 1.0, np.nan]))
    assert sc.shape == (4, 3) and tuple(sc[3]) == (128, 128, 128)


def test_topdown_and_occupancy_png(tmp_path: Path) -> None:
    vals = np.zeros((30, 40))
    vals[5:10, 5:20] = 1.5
    p = save_topdown_png(vals, np.array([-1.0, 2.0]), 0.05, tmp_path / "d.png", "t", "nats", trajectory_xy=np.array([[0, 2.5], [1, 3]]))
    img = cv2.imread(str(p))
    assert img is not None and img.shape[0] > 200
    explored = np.zeros((30, 40), bool)
    explored[2:25, 3:30] = True
    obst = np.zeros_like(explored)
    obst[10:12, 10:20] = True
    assert cv2.imread(str(save_occupancy_png(explored, obst, np.zeros(2), 0.05, tmp_path / "o.png", "occ"))) is not None


def test_side_by_side(tmp_path: Path) -> None:
    rgb = np.full((120, 160, 3), 90, np.uint8)
    m = np.zeros((2, 120, 160), bool)
    m[0, 10:50, 10:60] = True
    m[1, 60:110, 80:150] = True
    probs = np.array([[0.1, 0.8, 0, 0, 0, 0.1, 0], [0.2, 0, 0, 0, 0, 0.7, 0.1]], np.float32)
    raw = FrameDetections(m, probs, probs[[0, 1], [1, 5]], [1, 5], boxes_from_masks(m))
    img = side_by_side(rgb, raw, m[:1], np.array([[10, 10, 50, 40]]), np.array([1]), ["couch #3 0.80"],
                       ("couch", "potted plant", "bed", "toilet", "tv", "dining table"))
    assert img.shape[1] == 320 and img.shape[0] > 120
    # Left panel shows both detections, right only the label: the right panel changed fewer pixels.
    left, right = img[-120:, :160], img[-120:, 160:]
    assert (left != 90).any(axis=2).sum() > (right != 90).any(axis=2).sum()
    assert cv2.imread(str(save_png(tmp_path / "s.png", img))).shape == img.shape


def test_rerun_frame_classes_follow_the_written_labels(tmp_path: Path) -> None:
    """A frame whose projection holds more instances than labels (``min_label_score`` demoted one)
    records the labels' masks (the class image was built by position: it gave the demoted instance a
    label's class, or failed)."""
    from lookaround_cli.io import coco as coco_io
    from lookaround_cli.io.dataset import Dataset
    from lookaround_cli.labeling.artefacts import record_frame
    from lookaround_cli.labeling.projection import FrameProjection
    from lookaround_cli.labeling.synthetic import write_box_dataset

    write_box_dataset(tmp_path / "ds", episodes=1, frames=2, width=64, height=48, seed=0)
    ds = Dataset(tmp_path / "ds")
    labels = np.full((48, 64), -1, np.int32)
    labels[5:15, 5:15], labels[20:30, 30:40] = 0, 1
    masks = [labels == 0, labels == 1]
    proj = FrameProjection(labels, np.array([0, 1]), np.array([100, 100]),
                           np.array([[5, 5, 10, 10], [30, 20, 10, 10]], np.float64),
                           [coco_io.mask_to_rle(m) for m in masks])
    anns = [{"category_id": 4, "instance_id": 8, "bbox": [30.0, 20.0, 10.0, 10.0], "segmentation": proj.rles[1]}]
    got: dict = {}

    class Recorder:
        def log_frame(self, i, stamp_ns, intr, T, rgb, cls_img, boxes, classes, texts):
            got.update(cls_img=cls_img, classes=classes, texts=texts)

    names = ("couch", "potted plant", "bed", "toilet", "tv", "dining table")
    record_frame(Recorder(), ds, 0, anns, names, proj)
    assert np.array_equal(got["cls_img"], np.where(masks[1], 4, 0)) and got["texts"] == ["toilet #8"]
    # all labels written: the label image's classes, by instance row
    anns2 = [{**anns[0], "category_id": 2, "instance_id": 7, "segmentation": proj.rles[0]}, anns[0]]
    record_frame(Recorder(), ds, 0, anns2, names, proj)
    assert np.array_equal(got["cls_img"], np.where(masks[0], 2, np.where(masks[1], 4, 0)))
