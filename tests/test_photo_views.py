"""Photo-like views: every sampled view satisfies the photographer's constraints, checked independently."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.sim.generator import generate_apartment
from lookaround_cli.sim.photo_views import PhotoViewConfig, look_at, project_inside, sample_photo_views, write_photoset
from lookaround_cli.sim.simulator import SimConfig
from lookaround_cli.sim.view_factors import ViewFactorProbe


@pytest.fixture(scope="module")
def scene():
    return generate_apartment(6, "viewdep-source")


def test_look_at_puts_the_target_on_the_optical_axis_without_roll():
    eye, target = np.array([1.0, 2.0, 1.6]), np.array([3.0, -1.0, 0.4])
    T = look_at(eye, target)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    pc = R.T @ (target - eye)
    assert pc[0] == pytest.approx(0.0, abs=1e-12) and pc[1] == pytest.approx(0.0, abs=1e-12) and pc[2] > 0
    assert R[2, 0] == pytest.approx(0.0, abs=1e-12)  # image x axis horizontal: no roll
    assert R[2, 1] < 0  # image y axis points down
    # a roll turns the image axes about the same optical axis by exactly that angle
    Tr = look_at(eye, target, math.radians(10.0))
    np.testing.assert_allclose(Tr[:3, 2], R[:, 2], atol=1e-12)
    assert math.degrees(math.acos(np.clip(Tr[:3, 0] @ R[:, 0], -1, 1))) == pytest.approx(10.0)


def test_project_inside_margin():
    intr = Intrinsics(100.0, 100.0, 49.5, 39.5, 100, 80)
    T = np.eye(4)
    pts = np.array([[0.0, 0.0, 2.0], [0.9, 0.0, 2.0]])  # u = 49.5 + 45 = 94.5
    assert project_inside(pts, T, intr, 4)
    assert not project_inside(pts, T, intr, 6)
    assert not project_inside(np.array([[0.0, 0.0, -1.0]]), T, intr, 0)


def test_sampled_views_satisfy_every_constraint(scene):
    cfg = PhotoViewConfig()
    sim, views = sample_photo_views(scene, 14, cfg, SimConfig(width=160, height=120, seed=3), seed=3)
    probe = ViewFactorProbe(scene)  # the recorder's own view factors: an independent implementation
    intr = sim.intrinsics
    assert intr.fx == pytest.approx(80.0 / math.tan(math.radians(cfg.hfov_deg) / 2))
    classes = set()
    for v in views:
        out = sim.renderer.render(v.T_world_cam, intr, shading=False)
        f = probe.factors(out.instance, out.depth, v.T_world_cam, intr, [v.instance_id])[v.instance_id]
        assert f["box_inside"] == pytest.approx(1.0)  # untruncated
        assert f["mask_visible"] >= cfg.min_visible - 1e-9  # unoccluded
        assert f["front_angle_deg"] <= cfg.max_front_angle_deg + 1.0  # front or three-quarter
        assert f["front_angle_deg"] == pytest.approx(v.front_angle_deg, abs=1.0)
        h = v.T_world_cam[2, 3] - scene.floor_z
        assert cfg.eye_height_m[0] <= h <= cfg.eye_height_m[1]  # standing eye height
        assert scene.nav.is_free(v.T_world_cam[None, :2, 3], cfg.clearance_m)[0]  # on free floor
        ys, xs = np.nonzero(out.instance == v.instance_id)
        fill = max((xs.max() - xs.min() + 1) / intr.width, (ys.max() - ys.min() + 1) / intr.height)
        assert cfg.fill[0] - 0.02 <= fill <= cfg.fill[1] + 1e-9  # typical photo distance
        assert scene.instances[v.instance_id].class_id >= 1
        classes.add(v.category)
    assert len(classes) >= 3  # classes are drawn uniformly, not only the easiest object


def test_sampling_is_deterministic_per_seed(scene):
    _, a = sample_photo_views(scene, 3, sim_config=SimConfig(width=96, height=72, seed=1), seed=1)
    _, b = sample_photo_views(scene, 3, sim_config=SimConfig(width=96, height=72, seed=1), seed=1)
    _, c = sample_photo_views(scene, 3, sim_config=SimConfig(width=96, height=72, seed=2), seed=2)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.T_world_cam, y.T_world_cam)
    assert any(not np.array_equal(x.T_world_cam, y.T_world_cam) for x, y in zip(a, c))


def test_write_photoset_dataset_and_view_facts(scene, tmp_path):
    out = tmp_path / "photos"
    s = write_photoset(scene, out, 4, sim_config=SimConfig(width=96, height=72, seed=0))
    assert s["frames"] == 4 and sum(s["subjects"].values()) == 4
    gt = json.loads((out / "annotations" / "ground_truth.json").read_text())
    facts = json.loads((out / "annotations" / "photo_views.json").read_text())
    assert len(gt["images"]) == 4 and len(facts["views"]) == 4
    for v in facts["views"]:  # the subject of every photo is annotated in its frame
        anns = [a for a in gt["annotations"] if a["image_id"] == v["image_id"] and a["instance_id"] == v["instance_id"]]
        assert len(anns) == 1
    frames = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]
    np.testing.assert_allclose(np.reshape(frames[0]["T_world_cam"], (4, 4)), np.reshape(facts["views"][0]["T_world_cam"], (4, 4)), atol=1e-6)
    with pytest.raises(OutputExistsError):
        write_photoset(scene, out, 1, sim_config=SimConfig(width=96, height=72))


def test_bad_config_and_impossible_constraints_are_clear_errors(scene):
    with pytest.raises(InputError, match="fill"):
        PhotoViewConfig(fill=(0.9, 0.2)).validate()
    with pytest.raises(InputError, match="eye_height_m"):
        PhotoViewConfig(eye_height_m=(2.0, 1.0)).validate()
    impossible = PhotoViewConfig(fill=(0.99, 1.0), min_visible=1.0, max_front_angle_deg=0.0, tries=2, object_tries=2)
    with pytest.raises(InputError, match="no photo-like view"):
        sample_photo_views(scene, 1, impossible, SimConfig(width=64, height=48))


def test_cli_photos_writes_a_dataset_and_refuses_to_overwrite(scene, tmp_path, capsys):
    from lookaround_cli.cli.app import main

    scene.save(tmp_path / "scene")
    args = ["sim", "photos", str(tmp_path / "scene"), "--n", "2", "--width", "96", "--height", "72", "--out", str(tmp_path / "p")]
    assert main(args) == 0
    facts = json.loads((tmp_path / "p" / "annotations" / "photo_views.json").read_text())
    assert len(facts["views"]) == 2 and facts["config"]["min_visible"] == pytest.approx(0.85)
    capsys.readouterr()
    assert main(args) != 0  # exists: a one-line error naming the folder
    err = capsys.readouterr().err.strip()
    assert "--overwrite" in err and len(err.splitlines()) == 1
    assert main([*args[:-1], str(tmp_path / "q"), "--min-visible", "1.5"]) != 0
