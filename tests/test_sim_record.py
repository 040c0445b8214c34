"""Recording: ROS 2 MCAP logs with ground truth that ingest back with consistent poses; datasets; test sets; CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lookaround_cli.io.coco import load_coco, rle_to_mask
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.sim.generator import GeneratorConfig, generate_apartment
from lookaround_cli.policy.record import record
from lookaround_cli.sim.recorder import RecordConfig, min_area_for, write_testset
from lookaround_cli.sim.simulator import SimConfig


@pytest.fixture(scope="module")
def scene():
    return generate_apartment(1, "source", GeneratorConfig(rooms=4))


def _ingest_registered() -> bool:
    from lookaround_cli.cli.app import _register, app

    _register()
    return any((c.name or (c.callback.__name__ if c.callback else "")) == "ingest" for c in app.registered_commands)


def _free_space_violations(scene, ds: Dataset, i: int, j: int) -> tuple[float, int]:
    """Share of frame i's 3D points that frame j's camera would see *through* (no surface there).

    Occlusion is fine (something in front of the point); a ray from camera j that passes the
    point's position without hitting anything within 2 cm means depth and poses disagree.
    """
    from lookaround_cli.geometry.camera import backproject, transform_points
    from lookaround_cli.sim.renderer import Renderer

    K = ds.intrinsics(i)
    P = ds.poses()
    pts, _ = backproject(ds.load_depth(i), K)
    world = transform_points(P[i], pts.astype(np.float64))
    cj = P[j][:3, 3]
    pc = transform_points(np.linalg.inv(P[j]), world)
    u = pc[:, 0] / pc[:, 2] * K.fx + K.cx
    v = pc[:, 1] / pc[:, 2] * K.fy + K.cy
    view = (pc[:, 2] > 0.3) & (u > -0.5) & (u < K.width - 0.5) & (v > -0.5) & (v < K.height - 0.5)
    d = (world - cj)[view]
    t, _, _ = Renderer(scene).cast(cj.astype(np.float32), d.astype(np.float32))
    length = np.linalg.norm(d, axis=1)
    beyond = (t - 1.0) * length > 0.02
    return float(beyond.mean()) if len(d) else 0.0, int(len(d))


def test_record_ros2_bag_ingests_with_consistent_poses(scene, tmp_path):
    log = tmp_path / "run"
    s = record(scene, log, SimConfig(width=320, height=240, noise=False, seed=2), RecordConfig(steps=30, policy="frontier"))
    assert s.frames == 31 and (log / "metadata.yaml").is_file() and (log / "run.mcap").is_file()
    assert not list(tmp_path.glob(".run.partial-*"))
    gt = load_coco(log / "ground_truth.json")
    stamps = [im["stamp_ns"] for im in gt["images"]]
    assert len(stamps) == 31 and all(b - a == 100_000_000 for a, b in zip(stamps, stamps[1:]))
    assert gt["annotations"] and {a["category_id"] for a in gt["annotations"]} <= set(range(1, 7))
    for a in gt["annotations"]:
        assert scene.instances[a["instance_id"]].class_id == a["category_id"]
        m = rle_to_mask(a["segmentation"])
        assert m.shape == (240, 320) and m.sum() == a["area"] >= min_area_for(320, 240)
    if not _ingest_registered():
        pytest.skip("`lookaround ingest` is not registered yet; the bag itself was checked")
    from lookaround_cli.cli.app import main
    from lookaround_cli.geometry.consistency import check_pose_consistency

    out = tmp_path / "ds"
    assert main(["ingest", str(log), "--out", str(out), "--check-poses"]) == 0
    ds = Dataset(out)
    assert len(ds) == 31
    np.testing.assert_array_equal(ds.stamps_ns(), stamps)
    # Noise-free renders and exact poses: consecutive frames agree where they overlap (the rest is
    # occlusion and nearest-pixel lookups at grazing angles) ...
    check = check_pose_consistency(ds, n_pairs=8, gap=1)
    assert check.median > 0.95, check.summary()
    # The --check-poses figure itself (frames 10 apart; occluded points are not compared).
    assert check_pose_consistency(ds).median > 0.95
    # ... and, checked exactly against the scene, no camera ever sees through another frame's surface.
    for i, j in [(0, 1), (5, 6), (10, 20), (20, 30)]:
        bad, n = _free_space_violations(scene, ds, i, j)
        assert n == 0 or bad < 0.005, (i, j, bad)
    if ds.annotation_path().exists():
        attached = load_coco(ds.annotation_path())
        assert len(attached["annotations"]) == len(gt["annotations"])


def test_record_dataset_format(scene, tmp_path):
    out = tmp_path / "ds"
    s = record(scene, out, SimConfig(width=128, height=96, seed=0), RecordConfig(steps=12, policy="random-goals", fmt="dataset"))
    ds = Dataset(out)
    assert len(ds) == 13 == s.frames
    gt = load_coco(ds.annotation_path())
    assert [im["id"] for im in gt["images"]] == list(range(13))
    assert [im["file_name"] for im in gt["images"]] == [r.rgb for r in ds.records]
    assert [im["stamp_ns"] for im in gt["images"]] == ds.stamps_ns().tolist()
    assert ds.load_rgb(3).shape == (96, 128, 3) and ds.load_depth(3).max() > 0.5
    assert (out / "trajectory.png").is_file()
    with pytest.raises(Exception, match="exists"):
        record(scene, out, SimConfig(width=64, height=48), RecordConfig(steps=2, fmt="dataset"))


def test_testset_has_varied_headings_and_ground_truth(scene, tmp_path):
    s = write_testset(scene, tmp_path / "test", 10, SimConfig(width=128, height=96, seed=4))
    ds = Dataset(tmp_path / "test")
    assert len(ds) == 10 == s.frames
    # Heading of each view: its optical axis in the world x-y plane.
    yaw = np.array([math.atan2(T[1, 2], T[0, 2]) for T in ds.poses()])
    spread = np.abs(np.exp(1j * yaw).mean())  # 1 = all facing one way, ~0 = all round
    assert spread < 0.8
    gt = load_coco(ds.annotation_path())
    assert len(gt["images"]) == 10 and len(gt["annotations"]) >= 5


def test_cli_sim_commands(tmp_path):
    from lookaround_cli.cli.app import main

    sc = tmp_path / "scene"
    assert main(["sim", "scene", "--seed", "4", "--style", "plain", "--rooms", "4", "--out", str(sc)]) == 0
    assert (sc / "topdown.png").is_file() and (sc / "nav.png").is_file()
    assert json.loads((sc / "scene.json").read_text())["format"] == "lookaround-scene"
    assert main(["sim", "info", str(sc)]) == 0
    assert main(["sim", "scene", "--seed", "4", "--out", str(sc)]) == 2  # exists
    log = tmp_path / "log"
    assert main(["sim", "record", str(sc), "--steps", "4", "--width", "96", "--height", "72", "--compressed", "--out", str(log)]) == 0
    assert (log / "ground_truth.json").is_file()
    assert main(["sim", "record", str(sc), "--policy", "nope", "--steps", "2", "--out", str(tmp_path / "x")]) == 2
    assert main(["sim", "testset", str(sc), "--n", "3", "--width", "96", "--height", "72", "--out", str(tmp_path / "t")]) == 0
    assert main(["sim", "render", str(sc), "--n", "1", "--width", "96", "--height", "72", "--out", str(tmp_path / "pics")]) == 0
    assert (tmp_path / "pics" / "frame_sheet.png").is_file()
    assert main(["sim", "record", str(tmp_path / "missing"), "--out", str(tmp_path / "y")]) == 2
    # A user's labelled mesh becomes a scene too.
    from lookaround_cli.sim.ply import write_ply
    from test_sim_scene import _room_mesh

    V, F, inst = _room_mesh()
    write_ply(tmp_path / "room.ply", V, F, face_props={"instance": inst})
    (tmp_path / "classes.json").write_text(json.dumps({"3": "sofa"}))
    imp = tmp_path / "imported"
    assert main(["sim", "import", str(tmp_path / "room.ply"), "--classes", str(tmp_path / "classes.json"), "--out", str(imp)]) == 0
    assert json.loads((imp / "scene.json").read_text())["instances"][-1]["category"] == "couch"
    assert main(["sim", "import", str(tmp_path / "room.stl"), "--out", str(tmp_path / "z")]) == 2
