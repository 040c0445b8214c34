"""The gt-noisy stand-in fitted to a measured view table recovers known per-factor rates."""

from __future__ import annotations

import numpy as np
import pytest

from lookaround_cli.evaluation.noise_fit import fit_factor_noise, logistic_fit
from lookaround_cli.evaluation.view_agreement import Views
from lookaround_cli.mapping.noise import FactorNoiseModel, ViewDependentNoise

BINS = {"distance_m": (0.0, 2.0, 4.0, float("inf")), "front_angle_deg": (0.0, 90.0, 180.0001)}


def _views(n_obj: int = 300, per: int = 12, seed: int = 0) -> tuple[Views, dict]:
    """Views whose detection depends on distance only and whose class depends on the angle only."""
    rng = np.random.default_rng(seed)
    p_det = {0: 0.9, 1: 0.6, 2: 0.2}  # near, middle, far
    p_right = {0: 0.9, 1: 0.4}  # front half, back half
    obj = np.repeat(np.arange(n_obj), per)
    ref = rng.integers(1, 7, n_obj)[obj]
    dist = rng.uniform(0.5, 6.0, len(obj))
    ang = rng.uniform(0.0, 180.0, len(obj))
    db = np.searchsorted(BINS["distance_m"], dist, side="right") - 1
    ab = np.searchsorted(BINS["front_angle_deg"], ang, side="right") - 1
    det = rng.random(len(obj)) < np.vectorize(p_det.get)(db)
    right = rng.random(len(obj)) < np.vectorize(p_right.get)(ab)
    wrong = (ref % 6) + 1  # one fixed confuser per class
    pred = np.where(det, np.where(right, ref, wrong), 0)
    probs = np.zeros((len(obj), 7), np.float32)
    probs[np.arange(len(obj)), np.maximum(pred, 0)] = np.where(right, 0.8, 0.6)
    v = Views(np.arange(len(obj)), obj, ref, pred, det.astype(float), probs,
              {"distance_m": dist, "front_angle_deg": ang, "box_inside": np.full(len(obj), np.nan), "mask_visible": np.full(len(obj), np.nan)})
    return v, {"p_det": p_det, "p_right": p_right}


def test_logistic_fit_recovers_bin_rates():
    rng = np.random.default_rng(1)
    X = np.eye(3)[rng.integers(0, 3, 20000)]
    p = np.array([0.2, 0.5, 0.9])[X.argmax(1)]
    y = (rng.random(len(p)) < p).astype(float)
    b, c = logistic_fit(X, y, l2=1e-6)
    got = 1 / (1 + np.exp(-(b + c)))
    np.testing.assert_allclose(got, [y[X[:, k] > 0].mean() for k in range(3)], atol=1e-3)


def test_fit_recovers_the_factor_tables_and_confuser_share():
    views, truth = _views()
    model, report = fit_factor_noise(views, 6, BINS, reps=5)
    for b, p in truth["p_det"].items():
        assert model.p_detect({"distance_m": [1.0, 3.0, 5.0][b]}) == pytest.approx(p, abs=0.06)
    for b, p in truth["p_right"].items():
        assert 1 / (1 + np.exp(-model.accuracy_logit_of({"front_angle_deg": [45.0, 135.0][b]}))) == pytest.approx(p, abs=0.08)
    assert model.confuser_share == pytest.approx(1.0)
    assert model.object_sigma <= 0.5  # the views are independent given the factors: no object effect
    assert model.right_conf == (0.8, 0.8) and model.wrong_conf == (0.6, 0.6)
    back = FactorNoiseModel.from_dict(model.to_dict())
    assert back.p_detect({"distance_m": 5.0}) == pytest.approx(model.p_detect({"distance_m": 5.0}))
    assert report["targets"]["confuser_share"] == pytest.approx(1.0)


def test_object_difficulty_is_found_when_objects_differ():
    rng = np.random.default_rng(2)
    views, _ = _views(seed=3)
    obj = views.object_id
    hard = rng.random(obj.max() + 1) < 0.4  # 40 % of objects are wrong from every side
    pred = views.pred_class.copy()
    det = pred > 0
    pred[det & hard[obj]] = (views.ref_class[det & hard[obj]] % 6) + 1
    pred[det & ~hard[obj]] = views.ref_class[det & ~hard[obj]]
    v = Views(views.frame, obj, views.ref_class, pred, views.iou, views.probs, views.factors)
    model, report = fit_factor_noise(v, 6, BINS, reps=5)
    assert model.object_sigma >= 2.0
    best = min(report["object_sigma_trials"], key=lambda t: t["loss"])
    assert best["modal_correct_share"] == pytest.approx(report["targets"]["modal_correct_share_detected"], abs=0.08)


def test_noise_with_a_model_follows_the_factors():
    model = FactorNoiseModel(bins=BINS, detect_logit={"distance_m": (3.0, 0.0, -6.0)}, accuracy_logit={}, base_detect=0.5,
                             base_accuracy=0.999)
    noise = ViewDependentNoise(6, model=model, min_pixels=1, seed=0)
    inst = np.zeros((20, 20), np.int32)
    inst[2:8, 2:8], inst[10:18, 10:18] = 1, 2
    depth = np.full((20, 20), 2.0, np.float32)
    from lookaround_cli.geometry.camera import Intrinsics

    intr = Intrinsics(20.0, 20.0, 9.5, 9.5, 20, 20)
    lut = np.array([0, 3, 5])
    seen = {1: 0, 2: 0}
    for k in range(200):
        _, ids, bad = noise(inst, lut, depth, intr, np.eye(4), k, {1: {"distance_m": 1.0}, 2: {"distance_m": 5.0}})
        for i in ids:
            seen[int(i)] += 1
        assert not bad.any()
    assert seen[1] / 200 == pytest.approx(1 / (1 + np.exp(-3.0)), abs=0.06)  # near: almost always detected
    assert seen[2] / 200 < 0.03  # far: almost never


def test_explore_stand_in_with_a_fitted_model_uses_the_scene_view_factors(tmp_path):
    """gt-noisy while exploring: a model that detects only unoccluded views drops the occluded ones."""
    import json

    from lookaround_cli.policy.config import DetectorConfig
    from lookaround_cli.policy.detectors import make_online_detector
    from lookaround_cli.policy.interface import SensorFrame
    from lookaround_cli.sim.generator import generate_apartment
    from lookaround_cli.sim.simulator import SimConfig, Simulator
    from lookaround_cli.sim.view_factors import ViewFactorProbe

    scene = generate_apartment(2, "viewdep-target")
    bins = {"mask_visible": (0.0, 0.9, 1.0001)}
    model = FactorNoiseModel(bins=bins, detect_logit={"mask_visible": (-20.0, 20.0)}, accuracy_logit={}, base_detect=0.5,
                             base_accuracy=0.9999)
    path = tmp_path / "noise.json"
    path.write_text(json.dumps(model.to_dict()))
    sim = Simulator(scene, SimConfig(width=160, height=120, seed=0))
    src = make_online_detector(DetectorConfig(noise_model=str(path), min_pixels_at_640=1), scene.instance_class_lut(),
                               len(scene.classes), sim.intrinsics, tuple(scene.classes), scene)
    probe = ViewFactorProbe(scene)
    lut = scene.instance_class_lut()
    checked = 0
    for k in range(25):
        obs = sim.reset()
        frame = SensorFrame(obs.rgb, obs.depth, obs.T_world_cam, 0, sim.state, 0, ground_truth=obs)
        dets = src.detect(frame, k)
        task = np.where(lut[np.clip(obs.instance, 0, len(lut) - 1)] > 0, obs.instance, 0)
        f = probe.factors(task, obs.depth_clean, obs.T_world_cam, sim.intrinsics)
        found = {int(np.bincount(obs.instance[m].ravel()).argmax()) for m in dets.masks}
        for iid, fv in f.items():
            assert (iid in found) == (fv["mask_visible"] >= 0.9)
            checked += 1
    assert checked >= 5
