"""The premise measurement (view agreement) on constructed cases with known answers, and the simulator's view factors."""

from __future__ import annotations

import json
from pathlib import Path
import math

import numpy as np
import pytest

from lookaround_cli.evaluation.view_agreement import (AgreementConfig, Views, analyse_views, match_by_iou, mask_iou,
                                                      measure_view_agreement, object_statistics, write_agreement_report)
from lookaround_cli.core.detections import FrameDetections, boxes_from_masks
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.dataset import DatasetWriter

H, W = 30, 40
CLASSES = ("a", "b", "c")
K = len(CLASSES)


def _rect(x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    m = np.zeros((H, W), bool)
    m[y0:y1, x0:x1] = True
    return m


# Object id -> (true class, its mask in every frame). Rectangles that never overlap.
RECTS = {1: (1, (2, 2, 12, 12)), 2: (2, (15, 2, 25, 12)), 3: (3, (28, 2, 38, 12)), 4: (1, (2, 16, 12, 26))}
# Frames in which each object is annotated (its views).
SEEN = {1: [0, 1, 2, 3, 4], 2: [0, 1, 2, 3], 3: [0, 1], 4: [2, 3, 4]}
# Detections per (object, frame): (class, prob row over background, a, b, c); missing = not detected.
P1 = [0.0, 0.9, 0.1, 0.0]
P2 = [0.0, 0.2, 0.8, 0.0]
DETS = {
    (1, 0): (1, P1), (1, 1): (1, P1), (1, 2): (1, P1), (1, 3): (1, P1), (1, 4): (2, P2),  # 4 of 5 agree, modal right
    (2, 0): (3, [0.1, 0.0, 0.2, 0.7]), (2, 1): (3, [0.1, 0.0, 0.2, 0.7]), (2, 2): (2, [0.1, 0.0, 0.6, 0.3]),  # modal c: wrong
    (3, 0): (3, [0.0, 0.0, 0.0, 1.0]), (3, 1): (3, [0.0, 0.0, 0.0, 1.0]),  # two views only: left out
}
# Object 2 in frame 3: a detection shifted so that its IoU is 1/3 (under 0.5): not a match.
SHIFTED = (2, 3)
# Distances (m) per (object, frame): object 1's disagreeing view is the only one in [2, 3).
DIST = {(1, 0): 0.5, (1, 1): 0.5, (1, 2): 1.5, (1, 3): 1.5, (1, 4): 2.5,
        (2, 0): 3.5, (2, 1): 3.5, (2, 2): 3.5, (2, 3): 3.5, (3, 0): 1.0, (3, 1): 1.0, (4, 2): 0.5, (4, 3): 0.5, (4, 4): 0.5}
FRAMES = 5


class ListSource:
    """A detection source over constructed detections."""

    def __init__(self, frames: list[FrameDetections]) -> None:
        self.frames, self.name, self.class_names = frames, "constructed", CLASSES

    def get(self, index: int, depth: np.ndarray | None = None) -> FrameDetections:
        return self.frames[index]

    def describe(self) -> dict:
        return {"name": self.name, "kind": "test"}


def _detections() -> list[FrameDetections]:
    out = []
    for f in range(FRAMES):
        masks, probs, labels = [], [], []
        for (oid, fr), (cls, p) in DETS.items():
            if fr == f:
                masks.append(_rect(*RECTS[oid][1]))
                probs.append(p)
                labels.append(cls)
        if (SHIFTED[1]) == f:
            x0, y0, x1, y1 = RECTS[SHIFTED[0]][1]
            masks.append(_rect(x0 + 5, y0, x1 + 5, y1))  # overlaps half: IoU 50 / 150 = 1/3
            probs.append([0.0, 0.0, 1.0, 0.0])
            labels.append(2)
        # a low-score detection exactly on object 4: ignored by the score threshold
        if f == 2:
            masks.append(_rect(*RECTS[4][1]))
            probs.append([0.7, 0.3, 0.0, 0.0])
            labels.append(1)
        if not masks:
            out.append(FrameDetections.empty(H, W, K))
            continue
        m = np.stack(masks)
        p = np.asarray(probs, np.float32)
        lab = np.asarray(labels, np.int64)
        out.append(FrameDetections(m, p, p[np.arange(len(lab)), lab], lab, boxes_from_masks(m)))
    return out


@pytest.fixture(scope="module")
def constructed(tmp_path_factory):
    """A 5-frame dataset whose ground truth follows RECTS/SEEN (with view factors), and its detections."""
    root = tmp_path_factory.mktemp("agree") / "ds"
    intr = Intrinsics(40.0, 40.0, (W - 1) / 2, (H - 1) / 2, W, H)
    images, anns = [], []
    with DatasetWriter(root, rgb_format="png") as ds:
        ds.add_camera("cam", intr)
        for f in range(FRAMES):
            rec = ds.add_frame(rgb=np.zeros((H, W, 3), np.uint8), depth_m=np.full((H, W), 2.0, np.float32),
                               T_world_cam=np.eye(4), stamp_ns=f, camera="cam", episode="e")
            images.append(coco_io.make_image(f, W, H, rec.rgb))
            for oid, (cls, r) in RECTS.items():
                if f in SEEN[oid]:
                    view = {"distance_m": DIST[(oid, f)], "box_inside": 1.0 if oid != 2 else 0.6,
                            "mask_visible": 1.0, "front_angle_deg": 10.0 + 40 * f}
                    anns.append(coco_io.make_annotation(len(anns) + 1, f, cls, mask=_rect(*r), instance_id=oid, view=view))
        ds.write_annotations("ground_truth", coco_io.make_coco(images, anns, CLASSES))
    from lookaround_cli.io.dataset import Dataset

    return Dataset(root), ListSource(_detections())


def test_known_agreement(constructed):
    ds, src = constructed
    res = measure_view_agreement(ds, src)
    rows = {o["object_id"]: o for o in res.object_rows()}
    assert sorted(rows) == [1, 2, 4]  # object 3 has two views
    o1, o2, o4 = rows[1], rows[2], rows[4]
    assert (o1["views"], o1["detected"], o1["modal_class"], o1["modal_correct"]) == (5, 5, "a", True)
    assert o1["agreement"] == pytest.approx(0.8)
    assert (o2["views"], o2["detected"], o2["modal_class"], o2["modal_correct"]) == (4, 3, "c", False)
    assert o2["agreement"] == pytest.approx(2 / 3, abs=1e-4)
    assert o1["predicted"] == {"a": 4, "b": 1} and o2["predicted"] == {"c": 2, "b": 1} and rows[4]["predicted"] == {}
    assert (o4["views"], o4["detected"], o4["modal_class"], o4["modal_correct"], o4["agreement"]) == (3, 0, None, False, None)
    # entropy of the pooled rows, computed by hand
    pooled = (4 * np.array(P1) + np.array(P2)) / 5
    assert o1["entropy"] == pytest.approx(-sum(p * math.log(p) for p in pooled if p > 0), abs=1e-4)
    s = res.summary
    assert s["objects"] == 3 and s["objects_detected"] == 2 and s["views"] == 12 and s["views_detected"] == 8
    assert s["agreement_median"] == pytest.approx((0.8 + 2 / 3) / 2)
    assert s["modal_correct_share"] == pytest.approx(1 / 3) and s["modal_correct_share_detected"] == pytest.approx(0.5)
    assert s["view_detection_rate"] == pytest.approx(8 / 12)
    assert s["view_accuracy"] == pytest.approx(5 / 8)  # object 1: 4 right; object 2: 1 right
    assert res.per_class["a"]["objects"] == 2 and res.per_class["a"]["modal_correct_share"] == pytest.approx(0.5)
    assert res.per_class["b"]["agreement_median"] == pytest.approx(2 / 3)
    assert "c" not in res.per_class  # its only object is left out


def test_known_breakdown(constructed):
    ds, src = constructed
    res = measure_view_agreement(ds, src)
    dist = {(r["lo"], r["hi"]): r for r in res.factors["distance_m"]}
    # [0, 1): object 1 frames 0-1 (class a, modal a) and object 4 (never detected)
    r = dist[(0.0, 1.0)]
    assert (r["views"], r["objects"], r["detected"], r["agreement"], r["accuracy"]) == (5, 2, 2, 1.0, 1.0)
    assert r["detection_rate"] == pytest.approx(2 / 5)
    r = dist[(2.0, 3.0)]  # object 1's disagreeing view
    assert (r["views"], r["detected"], r["agreement"], r["accuracy"]) == (1, 1, 0.0, 0.0)
    r = dist[(3.0, 4.0)]  # object 2: 3 of 4 detected, 2 agree with its modal c, 1 is the true b
    assert (r["views"], r["detected"]) == (4, 3)
    assert r["agreement"] == pytest.approx(2 / 3) and r["accuracy"] == pytest.approx(1 / 3)
    trunc = {(r["lo"], r["hi"]): r for r in res.factors["box_inside"]}
    assert trunc[(0.5, 0.8)]["views"] == 4 and trunc[(0.99, 1.0001)]["views"] == 8
    assert sum(r["views"] for r in res.factors["front_angle_deg"]) == 12
    assert res.factors_known == {"distance_m": 1.0, "front_angle_deg": 1.0, "box_inside": 1.0, "mask_visible": 1.0}


def test_box_matching_and_threshold(constructed):
    ds, src = constructed
    res = measure_view_agreement(ds, src, AgreementConfig(match="box"))
    # the same numbers: rectangles have IoU equal to their boxes' IoU
    assert res.summary["views_detected"] == 8
    # a lower IoU threshold takes the shifted detection (IoU 1/3) as object 2's view in frame 3 (class b)
    res = measure_view_agreement(ds, src, AgreementConfig(iou=0.3))
    o2 = {o["object_id"]: o for o in res.object_rows()}[2]
    assert o2["detected"] == 4 and o2["agreement"] == pytest.approx(0.5)
    # with no score threshold, the low-score detection on object 4 in frame 2 counts
    res = measure_view_agreement(ds, src, AgreementConfig(score_threshold=0.0))
    o4 = {o["object_id"]: o for o in res.object_rows()}[4]
    assert (o4["detected"], o4["modal_class"], o4["modal_correct"], o4["agreement"]) == (1, "a", True, 1.0)


def test_matching_is_one_to_one():
    iou = np.array([[0.9, 0.6], [0.8, 0.0], [0.55, 0.52]])
    assert match_by_iou(iou, 0.5).tolist() == [0, -1, 1]
    a = np.stack([_rect(0, 0, 10, 10), _rect(0, 0, 5, 10)])
    assert mask_iou(a, a[:1]).ravel().tolist() == pytest.approx([1.0, 0.5])


def test_modal_tie_breaks_on_probability():
    # two views, classes a and b once each: the one with the larger probability wins
    v = Views(np.array([0, 1]), np.array([7, 7]), np.array([2, 2]), np.array([1, 2]), np.ones(2),
              np.array([[0, 0.55, 0.45, 0], [0, 0.1, 0.9, 0]], np.float32))
    st, _ = object_statistics(v, K)
    assert st.modal_class.tolist() == [2] and st.agreement.tolist() == [0.5] and st.modal_correct.tolist() == [True]


def test_report_files(constructed, tmp_path):
    ds, src = constructed
    res = measure_view_agreement(ds, src)
    out = tmp_path / "rep"
    paths = write_agreement_report(res, out)
    doc = json.loads(paths["json"].read_text())
    assert doc["summary"]["objects"] == 3 and doc["format"] == "lookaround-view-agreement"
    assert doc["created_by"].startswith("lookaround ")
    md = paths["markdown"].read_text()
    assert "| 3 | 2 | 12 | 66.7 % |" in md and "## By viewing distance (m)" in md
    import cv2

    png = cv2.imread(str(paths["png"]))
    assert png is not None and png.shape[0] > 100 and png.shape[1] > 400
    from lookaround_cli.errors import OutputExistsError

    with pytest.raises(OutputExistsError):
        write_agreement_report(res, out)
    write_agreement_report(res, out, overwrite=True)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "mine.txt").write_text("x")
    with pytest.raises(OutputExistsError):
        write_agreement_report(res, tmp_path / "other", overwrite=True)


def test_missing_factors_are_noted():
    v = Views(np.array([0, 1, 2]), np.array([1, 1, 1]), np.array([1, 1, 1]), np.array([1, 1, 0]), np.ones(3),
              np.tile(np.array([[0, 1, 0, 0]], np.float32), (3, 1)),
              {"distance_m": np.array([1.0, 2.0, 3.0]), "front_angle_deg": np.full(3, np.nan),
               "box_inside": np.full(3, np.nan), "mask_visible": np.full(3, np.nan)})
    res = analyse_views(v, CLASSES)
    assert list(res.factors) == ["distance_m"]
    assert any("front" in n for n in res.notes)
    assert res.summary["agreement_median"] == 1.0 and res.summary["detection_rate_median"] == pytest.approx(2 / 3)


# ----------------------------------------------------------------------------- simulator view factors
def _box_scene():
    """Camera at (0, 0, 1) looking along +x; object 1 ahead (front towards the camera), an occluder
    hiding its right half (world y < 0), object 3 off to the left and cut by the image border."""
    from lookaround_cli.sim.materials import Material
    from lookaround_cli.sim.mesh import box_from_bounds
    from lookaround_cli.sim.scene import Instance, Scene

    parts = [(1, box_from_bounds((2.9, -0.5, 0.5), (3.1, 0.5, 1.5))),
             (2, box_from_bounds((1.9, -1.0, 0.4), (2.1, 0.0, 1.6))),
             (3, box_from_bounds((1.9, 1.5, 0.75), (2.1, 2.5, 1.25)))]
    verts, tris, inst = [], [], []
    for iid, (v, t) in parts:
        tris.append(t + sum(len(x) for x in verts))
        verts.append(v)
        inst.append(np.full(len(t), iid, np.int32))
    instances = {1: Instance(1, "couch", 1, yaw=math.pi / 2), 2: Instance(2, "wall", 0),
                 3: Instance(3, "bed", 3, yaw=-math.pi / 2)}
    scene = Scene(np.concatenate(verts).astype(np.float32), np.concatenate(tris).astype(np.int32), np.concatenate(inst),
                  np.zeros(sum(len(t) for t in tris), np.int32), instances, [Material((0.5, 0.5, 0.5))])
    T = np.eye(4)
    T[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)  # columns: cam x = -y, cam y = -z, cam z = +x
    T[:3, 3] = (0.0, 0.0, 1.0)
    return scene.validate(), T


def test_sim_view_factors_on_known_geometry():
    from lookaround_cli.sim.renderer import RenderConfig, Renderer
    from lookaround_cli.sim.view_factors import ViewFactorProbe

    scene, T = _box_scene()
    intr = Intrinsics.from_hfov(math.pi / 2, 64, 48)
    out = Renderer(scene, RenderConfig(shading=False, threads=1)).render(T, intr)
    f = ViewFactorProbe(scene, threads=1).factors(out.instance, out.depth, T, intr)
    assert set(f) == {1, 2, 3}
    a = f[1]
    assert a["distance_m"] == pytest.approx(2.9, abs=1e-4)
    assert a["mask_visible"] == pytest.approx(0.5, abs=1e-6)  # its right half is hidden
    assert a["box_inside"] == 1.0
    assert a["front_angle_deg"] == pytest.approx(0.0, abs=1e-3)  # its front faces the camera
    assert f[2]["mask_visible"] == 1.0 and "front_angle_deg" not in f[2]  # no orientation known
    c = f[3]
    # object 3 spans u from its front-left corner (x 1.9, y 2.5) to its back-right one (x 2.1, y 1.5):
    # u = cx - f y / x, cut at the image border u = -0.5; vertically it lies inside the image
    u0, u1 = intr.cx - intr.fx * 2.5 / 1.9, intr.cx - intr.fx * 1.5 / 2.1
    assert c["box_inside"] == pytest.approx((u1 + 0.5) / (u1 - u0), abs=2e-3)
    assert c["mask_visible"] == 1.0
    assert c["front_angle_deg"] == pytest.approx(135.0, abs=0.01)  # it faces away, the camera sits behind-left


# ----------------------------------------------------------------------------- the label-free score
def test_map_consistency_known_numbers(constructed):
    """The ground truth read as map labels (instance ids, consensus classes): the numbers follow from DETS."""
    from lookaround_cli.labeling.map_consistency import ConsistencyConfig, measure_map_consistency

    ds, src = constructed
    labels = json.loads(ds.annotation_path("ground_truth").read_text())
    res = measure_map_consistency(ds, src, ConsistencyConfig(iou=0.5, match="mask"), labels=labels)
    rows = {r["instance_id"]: r for r in res.instance_rows()}
    assert sorted(rows) == [1, 2, 4]
    assert rows[1]["agreement"] == pytest.approx(0.8) and rows[1]["consistent_share"] == pytest.approx(0.8)
    assert rows[2]["agreement"] == pytest.approx(1 / 3, abs=1e-4) and rows[2]["consistent_share"] == pytest.approx(0.25)
    assert rows[4]["detected"] == 0 and rows[4]["consistent_share"] == 0.0 and rows[4]["agreement"] is None
    assert res.summary["consistency"] == pytest.approx((0.8 + 0.25 + 0.0) / 3)
    assert res.summary["detection_rate_mean"] == pytest.approx((1.0 + 0.75 + 0.0) / 3)
    assert res.summary["modal_is_consensus_share"] == pytest.approx(1 / 3)
    # box IoU 0.3 (the default) also takes the shifted detection (IoU 1/3): object 2 is detected in all 4 views
    res = measure_map_consistency(ds, src, labels=labels)
    assert {r["instance_id"]: r for r in res.instance_rows()}[2]["detected"] == 4


@pytest.fixture(scope="module")
def box_ds(tmp_path_factory):
    from lookaround_cli.labeling.synthetic import write_box_dataset

    root = tmp_path_factory.mktemp("agreecli") / "ds"
    write_box_dataset(root, episodes=1, frames=10, width=160, height=120, seed=4)
    return root


def test_bench_consistency_cli(box_ds, tmp_path, capsys):
    from lookaround_cli.cli.app import main

    out = tmp_path / "agree"
    assert main(["bench", "consistency", str(box_ds), "--detections", "gt", "--out", str(out)]) == 0
    doc = json.loads((out / "agreement.json").read_text())
    s = doc["summary"]
    # ground truth as detections: every view detected, with its true class
    assert s["objects"] == 6 and s["view_detection_rate"] == 1.0 and s["agreement_median"] == 1.0
    assert s["modal_correct_share"] == 1.0 and s["view_accuracy"] == 1.0 and s["entropy_median"] == 0.0
    assert doc["factors"]["distance_m"] and "front_angle_deg" not in doc["factors"]  # box scenes record no orientation
    assert sum(r["views"] for r in doc["factors"]["distance_m"]) == s["views"]
    assert (out / "agreement.md").is_file() and (out / "agreement.png").stat().st_size > 1000
    capsys.readouterr()
    assert main(["bench", "consistency", str(box_ds), "--detections", "gt", "--out", str(out)]) == 2  # exists
    assert "--overwrite" in capsys.readouterr().err
    # view-dependent class noise lowers the agreement
    assert main(["bench", "consistency", str(box_ds), "--detections", "gt-noisy:3", "--out", str(out), "--overwrite"]) == 0
    noisy = json.loads((out / "agreement.json").read_text())["summary"]
    assert noisy["agreement_mean"] < 1.0 and noisy["view_accuracy"] < 1.0
    rc = main(["bench", "consistency", str(box_ds), "--detections", "nosuch", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc != 0 and "nosuch" in err and "Traceback" not in err


def test_eval_consistency_cli(box_ds, tmp_path, capsys):
    from lookaround_cli.cli.app import main

    out = tmp_path / "cons"
    assert main(["eval", "--consistency", "--dataset", str(box_ds), "--detections", "gt", "--out", str(out)]) == 0
    clean = json.loads((out / "consistency.json").read_text())
    assert clean["format"] == "lookaround-map-consistency" and clean["summary"]["instances"] >= 5
    assert clean["summary"]["consistency"] > 0.8 and clean["summary"]["agreement_median"] == 1.0
    assert "consistency" in (out / "consistency.md").read_text()
    # the noisy detections on the clean map's instances: less consistent
    lab = tmp_path / "gt_labels.json"
    assert main(["label", str(box_ds), "--detections", "gt", "--out", str(lab)]) == 0
    assert main(["eval", "--consistency", "--dataset", str(box_ds), "--detections", "gt-noisy:3", "--labels", str(lab),
                 "--out", str(out)]) == 0
    noisy = json.loads((out / "consistency.json").read_text())
    assert noisy["inputs"]["instances"] == {"labels": str(lab)}
    assert noisy["summary"]["consistency"] < clean["summary"]["consistency"]
    capsys.readouterr()
    assert main(["eval", "--consistency", "--detections", "gt"]) != 0
    assert "--dataset" in capsys.readouterr().err


def test_rank_benchmark_statistics():
    """The benchmark's rank statistics against scipy and a hand count of concordant pairs."""
    from scipy.stats import spearmanr

    from benchmarks.consistency_rank import spearman_with_ci, verdict

    x = np.array([0.1, 0.4, 0.35, 0.8, 0.6, 0.2])
    y = np.array([10.0, 30.0, 20.0, 25.0, 40.0, 15.0])
    st = spearman_with_ci(x, y, draws=200)
    assert st["rho"] == pytest.approx(spearmanr(x, y)[0]) and st["n"] == 6
    # no ties: Kendall's tau = (concordant - discordant) / pairs, so the concordant share is (tau + 1) / 2
    from scipy.stats import kendalltau

    assert st["pairs_concordant"] == pytest.approx((kendalltau(x, y)[0] + 1) / 2)
    assert st["ci95"][0] <= st["rho"] <= st["ci95"][1]
    assert verdict(spearman_with_ci(np.arange(8.0), np.arange(8.0) ** 2, draws=200)) == "ranks usefully"
    assert verdict(spearman_with_ci(np.arange(8.0), -np.arange(8.0), draws=200)) == "misleading"
    assert verdict({"rho": 0.1, "ci95": [-0.5, 0.6]}) == "no evidence it ranks detectors"
    assert spearman_with_ci(np.array([1.0, np.nan]), np.array([1.0, 2.0]))["rho"] is None


def test_recorder_writes_view_factors(tmp_path):
    """`sim record` puts the view factors on every ground-truth annotation."""
    from lookaround_cli.bundled import find_bundled
    from lookaround_cli.policy.record import record
    from lookaround_cli.sim.recorder import RecordConfig
    from lookaround_cli.sim.scene import Scene
    from lookaround_cli.sim.simulator import SimConfig

    scene_dir = find_bundled(Path("data_samples/scenes/target-seed3"))
    if scene_dir is None:
        pytest.skip("bundled scene data_samples/scenes/target-seed3 not found")
    scene = Scene.load(scene_dir)
    out = tmp_path / "rec"
    record(scene, out, SimConfig(width=80, height=60, seed=2), RecordConfig(steps=8, policy="random-goals", fmt="dataset"))
    anns = json.loads((out / "annotations" / "ground_truth.json").read_text())["annotations"]
    if not anns:
        pytest.skip("the short recording saw no task object")
    for a in anns:
        v = a["view"]
        assert 0 < v["mask_visible"] <= 1 and 0 <= v["box_inside"] <= 1 and v["distance_m"] > 0
        assert v["unoccluded_px"] >= a["area"] and v["mask_visible"] == pytest.approx(a["area"] / v["unoccluded_px"], abs=1e-4)
        # the angle exactly when the scene knows the object's orientation
        assert ("front_angle_deg" in v) == (getattr(scene.instances[a["instance_id"]], "yaw", None) is not None)
