"""Occupancy grid from depth + pose: floor/obstacle classification, growth, frontier, collisions."""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from lookaround_cli.core.robot import AgentState
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.mapping.occupancy import OccupancyConfig, OccupancyGrid, near_cells
from lookaround_cli.sim.agent import base_pose, camera_mount
from lookaround_cli.sim.generator import generate_apartment
from lookaround_cli.sim.simulator import SimConfig, Simulator

INTR = Intrinsics.from_hfov(math.radians(79), 160, 120)


def _depth_of_floor_and_wall(T_world_cam: np.ndarray, wall_x: float) -> np.ndarray:
    """Analytic depth of a floor z = 0 and a wall x = wall_x seen by a camera."""
    v, u = np.mgrid[0:INTR.height, 0:INTR.width]
    d = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u, float)], -1) @ T_world_cam[:3, :3].T
    o = T_world_cam[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(d[..., 2] < 0, -o[2] / d[..., 2], np.inf)
        t_wall = np.where(d[..., 0] > 0, (wall_x - o[0]) / d[..., 0], np.inf)
    t = np.minimum(t_floor, t_wall)
    return np.where(np.isfinite(t), t, 0).astype(np.float32)


def test_floor_is_free_and_wall_is_obstacle():
    T_bl, T_lo = camera_mount(0.88)
    T = base_pose(AgentState(0.0, 0.0, 0.0)) @ T_bl @ T_lo
    depth = _depth_of_floor_and_wall(T, 3.0)
    g = OccupancyGrid(OccupancyConfig(cell_m=0.05, initial_size_m=4.0, pixel_stride=1), center=(0.0, 0.0))
    new = g.integrate(depth, INTR, T)
    assert new > 100 and g.version >= 1
    obs_xy = g.cell_to_world(*np.nonzero(g.obstacle))
    # Obstacles: only the wall's cells (x just at 3.0).
    assert len(obs_xy) > 10
    assert np.all(np.abs(obs_xy[:, 0] - 3.0) < 0.06)
    free_xy = g.cell_to_world(*np.nonzero(g.free))
    assert np.all(free_xy[:, 0] < 3.0) and np.all(free_xy[:, 0] > 0.5)
    # The grid grew to hold the far floor points (initial 4 m square centred on the robot).
    assert g.shape[0] >= 80 and g.origin[0] < -2.0 + 1e-9
    assert g.frontier().any()
    img = g.to_image()
    assert img.shape == g.shape + (3,)


def test_ceiling_points_are_ignored_and_collisions_block():
    g = OccupancyGrid(OccupancyConfig(initial_size_m=6.0, pixel_stride=1), center=(0.0, 0.0))
    T_bl, T_lo = camera_mount(0.88, pitch_deg=-60.0)  # looking up
    T = base_pose(AgentState(0.0, 0.0, 0.0)) @ T_bl @ T_lo
    v, u = np.mgrid[0:INTR.height, 0:INTR.width]
    d = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u, float)], -1) @ T[:3, :3].T
    with np.errstate(divide="ignore"):
        t = np.where(d[..., 2] > 0, (2.5 - 0.88) / d[..., 2], 0)
    g.integrate(t.astype(np.float32), INTR, T)
    assert not g.explored.any() and not g.obstacle.any()
    g.mark_visited(np.array([0.0, 0.0]), 0.18)
    assert g.explored.sum() > 30 and not g.obstacle.any()
    g.mark_collision(np.array([0.0, 0.0]), 0.0, 0.18)
    ys, xs = np.nonzero(g.obstacle)
    xy = g.cell_to_world(ys, xs)
    assert len(xy) and np.all((xy[:, 0] > 0.15) & (xy[:, 0] < 0.3)) and np.all(np.abs(xy[:, 1]) <= 0.1)


def test_map_from_simulated_depth_agrees_with_ground_truth():
    scene = generate_apartment(1, "plain", None)
    sim = Simulator(scene, SimConfig(width=160, height=120, noise=False))
    g = OccupancyGrid(center=(0.0, 0.0))
    for _ in range(6):
        st = sim.agent.random_state()
        for k in range(12):
            s = AgentState(st.x, st.y, st.yaw + k * math.pi / 6)
            obs = sim.render_at(sim.camera_pose(s))
            g.integrate(obs.depth, sim.intrinsics, obs.T_world_cam)
    nav = scene.nav
    blocked = ~nav.traversable
    ys, xs = np.nonzero(g.obstacle)
    xy = g.cell_to_world(ys, xs)
    # Distance from each mapped obstacle cell to the nearest ground-truth blocked nav cell.
    from scipy import ndimage

    dist = ndimage.distance_transform_edt(~blocked) * nav.cell_m
    iy, ix = nav.world_to_cell(xy)
    ok = (iy >= 0) & (iy < nav.shape[0]) & (ix >= 0) & (ix < nav.shape[1])
    near = dist[iy[ok], ix[ok]] <= 0.08
    assert len(xy) > 200 and near.mean() > 0.97
    # Mapped free cells are traversable floor (apart from floor seen under tables and beds whose
    # tops the low camera missed in that cell: a property of any depth-built map).
    ys, xs = np.nonzero(g.free)
    iy, ix = nav.world_to_cell(g.cell_to_world(ys, xs))
    ok = (iy >= 0) & (iy < nav.shape[0]) & (ix >= 0) & (ix < nav.shape[1])
    free_ok = ndimage.binary_dilation(nav.traversable, iterations=3)[iy[ok], ix[ok]]
    assert free_ok.mean() > 0.92


def test_near_cells_is_the_distance_transform_threshold():
    """The dilation gives exactly the cells of ``edt(~mask) * cell <= r`` (the planner's inflation),
    radii on and beside cell-distance boundaries, windows cut from a larger array, empty masks."""
    rng = np.random.default_rng(3)
    for t in range(400):
        h, w = (int(v) for v in rng.integers(1, 90, 2))
        mask = rng.random((h, w + 7)) < float(rng.choice([0.002, 0.02, 0.2]))
        mask = mask[:, 3:3 + w] if t % 2 else mask[:, :w]  # non-contiguous windows too
        cell = float(rng.choice([0.05, 0.1, 0.025]))
        r = float(rng.choice([0.0, cell, 5 * cell, 0.26, 0.25 + 1e-9, np.sqrt(2) * 4 * cell]))
        ref = ndimage.distance_transform_edt(~mask) * cell <= r if mask.any() else np.zeros(mask.shape, bool)
        got = near_cells(mask, r, cell)
        assert got.dtype == bool and got.shape == mask.shape
        assert np.array_equal(got, ref), (t, h, w, cell, r)
    one = np.zeros((11, 11), bool)
    one[5, 5] = True
    assert near_cells(one, 0.1, 0.05).sum() == 13  # the 13 cells within 2 cells of the centre
