"""Renderer exactness: depth, pixel footprint, instance masks, intrinsics round trips, shading basics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lookaround_cli.geometry.camera import Intrinsics, backproject, transform_points
from lookaround_cli.sim.agent import R_LINK_OPTICAL
from lookaround_cli.sim.materials import Material
from lookaround_cli.sim.mesh import MeshBuilder, box
from lookaround_cli.sim.renderer import Renderer, camera_rays
from lookaround_cli.sim.scene import Instance, Scene

# Odd intrinsics on purpose: non-square pixels and an off-centre principal point.
INTR = Intrinsics(fx=300.0, fy=280.0, cx=150.3, cy=110.7, width=320, height=240)


def _scene(boxes: list[tuple[tuple, tuple, int, int]], emissive: bool = False) -> Scene:
    """Boxes as (size, centre, instance id, class id)."""
    mb = MeshBuilder()
    inst = {}
    for size, centre, iid, cid in boxes:
        v, t = box(size, centre)
        mb.add(v, t, iid, 0)
        inst[iid] = Instance(iid, "couch" if cid == 1 else "thing", cid)
    V, F, ti, tm = mb.build()
    mat = Material((0.8, 0.3, 0.2), "emissive" if emissive else "plain", 0.5, 0.0)
    return Scene(V, F, ti, tm, inst, [mat]).validate()


def _pose_looking_plus_x(height: float = 1.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R_LINK_OPTICAL  # optical z -> world +x, optical x -> world -y, optical y -> world -z
    T[:3, 3] = (0.0, 0.0, height)
    return T


def _normalised_pixel_grid(intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
    return (u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy


def test_box_depth_and_pixel_footprint_are_exact():
    # A 1.0 x 1.2 x 0.8 m box whose front face is 2.5 m ahead of the camera.
    sc = _scene([((1.0, 1.2, 0.8), (3.0, 0.0, 1.0), 5, 1)])
    out = Renderer(sc).render(_pose_looking_plus_x(), INTR)
    xn, yn = _normalised_pixel_grid(INTR)
    # Ray (xn, yn, 1) in the optical frame hits the plane x = 2.5 at (2.5, -2.5 xn, 1 - 2.5 yn).
    half_w, half_h = 0.6, 0.4
    expected = (np.abs(2.5 * xn) <= half_w) & (np.abs(2.5 * yn) <= half_h)
    borderline = (np.abs(np.abs(2.5 * xn) - half_w) < 1e-4) | (np.abs(np.abs(2.5 * yn) - half_h) < 1e-4)
    hit = out.instance == 5
    assert np.array_equal(hit[~borderline], expected[~borderline])
    assert hit.sum() == expected.sum() > 1000
    np.testing.assert_allclose(out.depth[hit], 2.5, atol=1e-5)
    assert np.all(out.depth[~hit] == 0)
    assert np.all(out.class_id[hit] == 1) and np.all(out.class_id[~hit] == 0)
    assert np.all(out.triangle[~hit] == -1) and np.all(out.triangle[hit] >= 0)
    # The footprint in pixels: width 1.2 m * fx / 2.5 m, height 0.8 m * fy / 2.5 m.
    cols = np.flatnonzero(hit.any(0))
    rows = np.flatnonzero(hit.any(1))
    assert abs(len(cols) - 1.2 * INTR.fx / 2.5) <= 1
    assert abs(len(rows) - 0.8 * INTR.fy / 2.5) <= 1
    # Centred on the principal point (within a pixel), which Open3D's +0.5 helper would shift.
    assert abs((cols[0] + cols[-1]) / 2 - INTR.cx) <= 0.5
    assert abs((rows[0] + rows[-1]) / 2 - INTR.cy) <= 0.5


def test_pixel_centre_convention_differs_from_open3d_helper():
    d = camera_rays(INTR).reshape(INTR.height, INTR.width, 3)
    # Pixel (0, 0) looks along ((0 - cx) / fx, (0 - cy) / fy, 1).
    np.testing.assert_allclose(d[0, 0], [-INTR.cx / INTR.fx, -INTR.cy / INTR.fy, 1.0], rtol=1e-6)
    np.testing.assert_allclose(d[7, 11], [(11 - INTR.cx) / INTR.fx, (7 - INTR.cy) / INTR.fy, 1.0], rtol=1e-6)


def test_instance_masks_match_geometry_with_occlusion():
    near = ((1.0, 1.0, 1.0), (3.0, 0.3, 1.0), 1, 1)
    far = ((1.0, 4.0, 3.0), (6.0, 0.0, 1.0), 2, 0)
    sc = _scene([near, far])
    out = Renderer(sc).render(_pose_looking_plus_x(), INTR)
    pts, idx = backproject(out.depth, INTR)
    world = transform_points(_pose_looking_plus_x(), pts.astype(np.float64))
    ids = out.instance.reshape(-1)[idx]
    assert set(np.unique(ids)) == {1, 2}
    # Every pixel's 3D point lies on the front face of the box it is labelled with.
    np.testing.assert_allclose(world[ids == 1, 0], 2.5, atol=1e-4)
    np.testing.assert_allclose(world[ids == 2, 0], 5.5, atol=1e-4)
    assert np.all(np.abs(world[ids == 1, 1] - 0.3) <= 0.5 + 1e-4)
    assert np.all(np.abs(world[ids == 2, 1]) <= 2.0 + 1e-4)
    # Where the near box is, the far one is hidden: no pixel of box 2 projects inside box 1's face.
    inside_near = (np.abs(world[:, 1] - 0.3) < 0.5 - 1e-3) & (np.abs(world[:, 2] - 1.0) < 0.5 - 1e-3)
    assert not np.any(inside_near & (ids == 2))


def test_intrinsics_round_trips():
    intr = Intrinsics.from_hfov(math.radians(79.0), 320, 240)
    # The outer edge of the outermost pixel lies at half the field of view.
    assert math.degrees(math.atan((intr.width - 1 - intr.cx + 0.5) / intr.fx)) * 2 == pytest.approx(79.0)
    assert Intrinsics.from_K(intr.K, 320, 240) == intr
    assert Intrinsics.from_dict(intr.to_dict()) == intr
    # A render at twice the resolution with scaled intrinsics sees the same surface.
    sc = _scene([((2.0, 6.0, 3.0), (4.0, 0.0, 1.0), 3, 0)])
    r = Renderer(sc)
    T = _pose_looking_plus_x()
    T[:3, :3] = T[:3, :3] @ np.array([[1, 0, 0], [0, math.cos(0.2), -math.sin(0.2)], [0, math.sin(0.2), math.cos(0.2)]])
    lo = r.render(T, intr)
    hi = r.render(T, intr.scaled(2.0, 2.0))
    pts_lo, _ = backproject(lo.depth, intr)
    pts_hi, _ = backproject(hi.depth, intr.scaled(2.0, 2.0))
    w_lo = transform_points(T, pts_lo.astype(np.float64))
    w_hi = transform_points(T, pts_hi.astype(np.float64))
    # Both back-project onto the box's front face x = 3.0 (up to float32 depth precision).
    np.testing.assert_allclose(w_lo[:, 0], 3.0, atol=2e-4)
    np.testing.assert_allclose(w_hi[:, 0], 3.0, atol=2e-4)


def test_shading_and_emissive_colours():
    sc = _scene([((1.0, 1.0, 1.0), (3.0, 0.0, 1.0), 1, 0)])
    out = Renderer(sc).render(_pose_looking_plus_x(), INTR)
    hit = out.depth > 0
    assert out.rgb.shape == (240, 320, 3) and out.rgb.dtype == np.uint8
    assert np.all(out.rgb[~hit] == 0)
    assert out.rgb[hit].mean() > 20
    emis = _scene([((1.0, 1.0, 1.0), (3.0, 0.0, 1.0), 1, 0)], emissive=True)
    e = Renderer(emis).render(_pose_looking_plus_x(), INTR)
    np.testing.assert_allclose(e.rgb[e.depth > 0].mean(0), np.array([0.8, 0.3, 0.2]) * 255, atol=2)
    # Depth-only mode.
    assert Renderer(sc).render(_pose_looking_plus_x(), INTR, shading=False).rgb is None
