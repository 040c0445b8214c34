"""The view-dependent family: deterministic per seed, and each cause does what it claims, on known geometry."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from lookaround_cli.core.robot import Action
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.sim.generator import generate_apartment
from lookaround_cli.sim.materials import Material, linear_to_srgb_lut
from lookaround_cli.sim.mesh import MeshBuilder, box
from lookaround_cli.sim.photo_views import look_at
from lookaround_cli.sim.renderer import Renderer
from lookaround_cli.sim.scene import Instance, PointLight, Scene
from lookaround_cli.sim.simulator import SimConfig, Simulator
from lookaround_cli.sim.styles import LightingStyle, ViewStyle, get_style

INTR = Intrinsics.from_hfov(math.radians(70.0), 160, 120)
QUIET = ViewStyle()  # every view-dependent effect off


@pytest.fixture(scope="module")
def scene():
    return generate_apartment(5, "viewdep-target")


def _floor_scene(material: Material, view: ViewStyle, lamp=(0.0, 0.0, 2.0)) -> Scene:
    """A 6 x 6 m floor tile (instance 1) under one lamp, no window light."""
    mb = MeshBuilder()
    v, t = box((6.0, 6.0, 0.02), (0.0, 0.0, -0.01))
    mb.add(v, t, 1, 0)
    V, F, ti, tm = mb.build()
    light = LightingStyle(ambient=0.05, lamp_intensity=1.0, lamp_falloff_m=100.0, sun_intensity=0.0)
    return Scene(V, F, ti, tm, {1: Instance(1, "floor")}, [material], lights=[PointLight(lamp)], lighting=light,
                 view=view).validate()


def test_same_seed_same_scene_and_pixels(scene):
    again = generate_apartment(5, "viewdep-target")
    np.testing.assert_array_equal(scene.vertices, again.vertices)
    np.testing.assert_array_equal(scene.tri_material, again.tri_material)
    assert [m.to_dict() for m in scene.materials] == [m.to_dict() for m in again.materials]
    other = generate_apartment(6, "viewdep-target")
    assert len(other.vertices) != len(scene.vertices) or not np.array_equal(other.vertices, scene.vertices)
    obs = []
    for sc in (scene, again):
        sim = Simulator(sc, SimConfig(width=160, height=120, seed=3))
        o = [sim.reset()]
        for a in (Action.TURN_LEFT, Action.FORWARD, Action.TURN_RIGHT):
            o.append(sim.step(a)[0])
        obs.append(o)
    for a, b in zip(*obs):
        np.testing.assert_array_equal(a.rgb, b.rgb)
        np.testing.assert_array_equal(a.depth, b.depth)


def test_scene_file_round_trip_keeps_view_style_gloss_and_fronts(scene, tmp_path):
    scene.save(tmp_path / "s")
    back = Scene.load(tmp_path / "s")
    assert back.view == scene.view and back.view is not None
    assert [m.to_dict() for m in back.materials] == [m.to_dict() for m in scene.materials]
    assert any(m.specular > 0 for m in back.materials) and any(m.reflect > 0 for m in back.materials)
    assert all(back.instances[i.id].yaw == pytest.approx(i.yaw, abs=1e-6) for i in scene.task_instances())
    T = look_at(np.array([2.0, 2.0, 1.2]), np.array([4.0, 3.0, 0.5]))
    a, b = Renderer(back).render(T, INTR).rgb.astype(int), Renderer(scene).render(T, INTR).rgb.astype(int)
    assert np.abs(a - b).max() <= 1  # colours are stored to 4 decimals in scene.json


def test_old_styles_have_no_view_style_and_matte_materials():
    for name in ("source", "target", "shifted", "mild", "plain"):
        assert get_style(name).view is None
    sc = generate_apartment(1, "source")
    assert sc.view is None and all(m.specular == 0 and m.reflect == 0 for m in sc.materials)
    assert all("specular" not in m.to_dict() for m in sc.materials)


def test_blinn_phong_highlight_sits_at_the_mirror_point():
    lamp = np.array([0.0, 0.0, 2.0])
    eye = np.array([-2.0, 0.0, 1.0])
    # mirror point: where the line from the eye to the lamp's mirror image (0, 0, -2) meets z = 0
    s = eye[2] / (eye[2] + lamp[2])
    expected = eye + s * (np.array([lamp[0], lamp[1], -lamp[2]]) - eye)
    target = expected + np.array([0.3, 0.2, 0.0])  # aim beside it, so the highlight is off-centre
    glossy = Material((0.0, 0.0, 0.0), "plain", 1.0, 0.0, specular=0.2, shininess=400.0)  # black: only the highlight
    sc = _floor_scene(glossy, QUIET, tuple(lamp))
    T = look_at(eye, target)
    out = Renderer(sc).render(T, INTR)
    lum = out.rgb.astype(float).sum(2)
    assert 0 < lum.max() < 3 * 250  # not saturated, so the peak is where the highlight peaks
    vs, us = np.nonzero(lum >= 0.95 * lum.max())
    v, u = int(round(vs.mean())), int(round(us.mean()))
    # back-project the brightest pixel onto the floor z = 0
    ray = T[:3, :3] @ np.array([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, 1.0])
    hit = eye + ray * (-eye[2] / ray[2])
    assert np.linalg.norm(hit[:2] - expected[:2]) < 0.08
    # a matte floor has no highlight there
    matte = Renderer(_floor_scene(dataclasses.replace(glossy, rgb=(0.3, 0.3, 0.3), specular=0.0), QUIET, tuple(lamp))).render(T, INTR)
    assert lum[v, u] > matte.rgb.astype(float).sum(2)[v, u] + 60


def test_gloss_makes_the_same_point_look_different_from_two_directions():
    lamp = (0.0, 0.0, 2.0)
    glossy = Material((0.4, 0.4, 0.4), "plain", 1.0, 0.0, specular=1.5, shininess=80.0)
    point = np.array([0.5, 0.0, 0.0])
    colours = {}
    for name, mat in (("glossy", glossy), ("matte", dataclasses.replace(glossy, specular=0.0))):
        r = Renderer(_floor_scene(mat, QUIET, lamp))
        # two cameras 2 m from the point: one near the mirror direction of the lamp, one opposite
        vals = []
        # one camera in the lamp's mirror direction, one on the lamp's side
        for away in (np.array([0.5, 0.0, 2.0]), np.array([-1.5, 0.0, 1.5])):
            eye = point + 2.0 * away / np.linalg.norm(away)
            out = r.render(look_at(eye, point), INTR)
            vals.append(float(out.rgb[int(round(INTR.cy)), int(round(INTR.cx))].astype(float).mean()))
        colours[name] = vals
    assert colours["matte"][0] == pytest.approx(colours["matte"][1], abs=1.0)  # Lambert: view-independent
    assert abs(colours["glossy"][0] - colours["glossy"][1]) > 20.0


def test_auto_exposure_brings_a_uniform_view_to_the_key():
    lut = linear_to_srgb_lut(4096)
    for level in (0.02, 0.08, 0.3):
        vs = ViewStyle(auto_exposure=1.0, exposure_key=0.18, exposure_range=(0.01, 100.0))
        sc = _floor_scene(Material((0.5, 0.5, 0.5)), vs)
        r = Renderer(sc)
        rad = np.full((INTR.height * INTR.width, 3), level * 4095.0, np.float32)
        out = r._expose(rad, INTR.height, INTR.width)
        assert np.abs(out.astype(int) - int(lut[int(0.18 * 4095)])).max() <= 1
    # a bright window in view darkens the rest: the same dark pixels come out darker
    vs = ViewStyle(auto_exposure=1.0, exposure_key=0.18, exposure_range=(0.01, 100.0))
    r = Renderer(_floor_scene(Material((0.5, 0.5, 0.5)), vs))
    dark = np.full((INTR.height, INTR.width, 3), 0.05 * 4095.0, np.float32)
    with_window = dark.copy()
    with_window[:, : INTR.width // 4] = 4095.0
    a = r._expose(dark.reshape(-1, 3).copy(), INTR.height, INTR.width).reshape(dark.shape)
    b = r._expose(with_window.reshape(-1, 3).copy(), INTR.height, INTR.width).reshape(dark.shape)
    assert int(b[0, -1, 0]) < int(a[0, -1, 0]) - 40


def test_white_balance_neutralises_a_colour_cast_and_glare_spreads_light():
    vs = ViewStyle(white_balance=1.0)
    r = Renderer(_floor_scene(Material((0.5, 0.5, 0.5)), vs))
    cast = np.tile(np.array([0.3, 0.2, 0.1], np.float32) * 4095.0, (INTR.height * INTR.width, 1))
    out = r._expose(cast, INTR.height, INTR.width).reshape(INTR.height, INTR.width, 3)
    assert np.ptp(out[0, 0].astype(int)) <= 1  # grey after balancing
    vs = ViewStyle(glare_threshold=0.9, glare_strength=0.5, glare_sigma_px=10.0)
    r = Renderer(_floor_scene(Material((0.5, 0.5, 0.5)), vs))
    img = np.full((INTR.height, INTR.width, 3), 0.02 * 4095.0, np.float32)
    img[50:70, 70:90] = 3.0 * 4095.0  # a window, three times brighter than white
    out = r._expose(img.reshape(-1, 3).copy(), INTR.height, INTR.width).reshape(img.shape).astype(int)
    no_glare = Renderer(_floor_scene(Material((0.5, 0.5, 0.5)), QUIET))._expose(img.reshape(-1, 3).copy(), INTR.height, INTR.width)
    no_glare = no_glare.reshape(img.shape).astype(int)
    assert out[60, 100, 0] > no_glare[60, 100, 0] + 10  # halo 10 px beside the window
    assert out[5, 5, 0] == no_glare[5, 5, 0]  # far away: untouched


def test_motion_blur_only_while_turning(scene):
    sim = Simulator(scene, SimConfig(width=160, height=120, seed=0, noise=False))
    sim.reset()
    before = sim.camera_pose()
    turned, _ = sim.step(Action.TURN_LEFT)
    assert sim.motion_blur_px(before, before) == pytest.approx(0.0, abs=1e-9)
    expected = sim.intrinsics.fx * math.radians(30.0) * scene.view.exposure_s / 0.1  # 30 degrees in one 0.1 s frame
    assert sim.motion_blur_px(before, turned.T_world_cam) == pytest.approx(expected, rel=1e-6)
    assert expected > 4
    sharp = sim.render_at(turned.T_world_cam, noise=False)
    # the observation after a turn is the sharp render smeared horizontally over that many pixels
    np.testing.assert_array_equal(turned.rgb, cv2.blur(sharp.rgb, (int(round(expected)), 1)))
    assert not np.array_equal(turned.rgb, sharp.rgb)
    moved, _ = sim.step(Action.FORWARD)  # no turn: no blur
    np.testing.assert_array_equal(moved.rgb, sim.render_at(moved.T_world_cam, noise=False).rgb)


def test_object_backs_differ_from_fronts_and_fronts_point_the_right_way(scene):
    n_back = 0
    for inst in scene.task_instances():
        if inst.category not in ("couch", "tv"):
            continue
        sel = np.flatnonzero(scene.tri_instance == inst.id)
        tri = scene.vertices[scene.triangles[sel]].astype(float)
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area = np.linalg.norm(n, axis=1)
        n = n / np.maximum(area, 1e-12)[:, None]
        f = inst.front()
        along = n[:, :2] @ f
        mats = scene.tri_material[sel]

        def dominant(keep):
            return int(np.argmax(np.bincount(mats[keep], weights=area[keep])))

        back, _front = dominant(along < -0.7), dominant(along > 0.7)
        assert back not in set(mats[along > 0.7].tolist())  # most of the back is a material the front has not
        n_back += 1
        if inst.category == "tv":  # the screen (a "screen" material) is on the front side
            scr = [i for i, m in zip(sel, scene.tri_material[sel]) if scene.materials[m].kind == "screen"]
            body = scene.vertices[scene.triangles[sel]].reshape(-1, 3).mean(0)
            cen = scene.vertices[scene.triangles[scr]].reshape(-1, 3).mean(0)
            assert (cen - body)[:2] @ f > 0.005
    assert n_back >= 2
    # the source family keeps one material per part: fronts and backs alike
    src = generate_apartment(5, "source")
    couch = next(i for i in src.task_instances() if i.category == "couch")
    sel = np.flatnonzero(src.tri_instance == couch.id)
    assert len(set(src.tri_material[sel].tolist())) <= 4


def test_free_standing_furniture_and_floor_occluders_appear():
    free, occluders, n = 0, 0, 0
    for seed in (1, 2, 3):
        sc = generate_apartment(seed, "viewdep-source")
        base = generate_apartment(seed, "source")
        occluders += sum(i.category in ("box", "stool", "lamp", "chair", "clutter") for i in sc.instances.values()) - \
            sum(i.category in ("box", "stool", "lamp", "chair", "clutter") for i in base.instances.values())
        for inst in sc.task_instances():
            if inst.category != "couch":
                continue
            n += 1
            sel = sc.triangles[sc.tri_instance == inst.id]
            c = sc.vertices[sel].reshape(-1, 3).mean(0)[:2]
            behind = c - inst.front() * 1.0  # 1 m behind a wall couch is a wall or outside
            free += bool(sc.nav.is_free(behind[None], 0.1)[0])
    assert n >= 3 and free >= 1 and occluders > 0
