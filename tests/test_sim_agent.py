"""The agent: motion, turning, collisions, camera mount; it never passes through walls."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest

from lookaround_cli.core.robot import Action, AgentState
from lookaround_cli.errors import InputError
from lookaround_cli.sim.agent import Agent, AgentConfig, base_pose, camera_mount
from lookaround_cli.sim.generator import generate_apartment
from lookaround_cli.sim.simulator import SimConfig, Simulator


@pytest.fixture(scope="module")
def scene():
    return generate_apartment(2, "source")


def test_turns_and_forward_steps(scene):
    ag = Agent(scene.nav, AgentConfig(), np.random.default_rng(0))
    st = ag.random_state()
    ag.reset(st)
    for _ in range(12):
        r = ag.step(Action.TURN_LEFT)
        assert not r.collided and r.moved_m == 0
    assert math.isclose(math.cos(ag.state.yaw - st.yaw), 1.0, abs_tol=1e-9)
    ag.step(Action.TURN_RIGHT)
    assert math.isclose(math.sin(ag.state.yaw - st.yaw), -0.5, abs_tol=1e-9)
    assert ag.step(Action.STOP).state == ag.state
    # Forward moves 0.25 m along the heading unless blocked.
    for _ in range(50):
        before = ag.state
        r = ag.step(Action.FORWARD)
        if not r.collided:
            assert r.moved_m == pytest.approx(0.25, abs=1e-9)
            np.testing.assert_allclose(r.state.xy - before.xy, 0.25 * np.array([math.cos(before.yaw), math.sin(before.yaw)]), atol=1e-9)
            break
        ag.step(Action.TURN_LEFT)
    else:
        pytest.fail("no free direction found")


def test_collision_stops_motion_and_is_reported(scene):
    ag = Agent(scene.nav, AgentConfig(), np.random.default_rng(1))
    ag.reset(ag.random_state())
    collided = False
    for _ in range(200):
        r = ag.step(Action.FORWARD)
        if r.collided:
            collided = True
            assert r.moved_m < 0.25
            again = ag.step(Action.FORWARD)
            assert again.collided and again.moved_m < 0.02
            break
    assert collided
    with pytest.raises(InputError, match="not on free navigable floor"):
        ag.reset(AgentState(-50.0, -50.0, 0.0))


def _surfaces_scene(scene):
    keep = np.isin(scene.tri_instance, [i for i, inst in scene.instances.items() if inst.category not in ("floor", "ceiling", "rug")])
    rc = o3d.t.geometry.RaycastingScene()
    rc.add_triangles(o3d.core.Tensor(scene.vertices), o3d.core.Tensor(scene.triangles[keep].astype(np.uint32)))
    return rc


def test_agent_never_passes_through_walls(scene):
    rc = _surfaces_scene(scene)
    rng = np.random.default_rng(3)
    ag = Agent(scene.nav, AgentConfig(actuation_noise=True), rng)
    ag.reset(ag.random_state())
    heights = np.array([0.1, 0.4, 0.8, 1.2], np.float32)
    prev = ag.state
    moves = collisions = 0
    for _ in range(600):
        a = rng.choice([Action.FORWARD] * 4 + [Action.TURN_LEFT, Action.TURN_RIGHT])
        r = ag.step(a)
        collisions += int(r.collided)
        if r.collided:  # turn away by a random amount
            for _ in range(int(rng.integers(2, 10))):
                ag.step(Action.TURN_LEFT)
        if r.moved_m > 0:
            moves += 1
            # No surface between the old and the new centre at any body height.
            d = np.array([r.state.x - prev.x, r.state.y - prev.y, 0.0], np.float32)
            rays = np.array([[prev.x, prev.y, h, *d] for h in heights], np.float32)
            t = rc.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
            assert np.all(t > 1.0), f"crossed a surface between {prev} and {r.state}"
            # The body keeps its radius from every surface (up to the grid resolution).
            pts = np.array([[r.state.x, r.state.y, h] for h in heights], np.float32)
            dist = rc.compute_distance(o3d.core.Tensor(pts)).numpy()
            assert dist.min() >= ag.config.radius_m - 0.005, dist.min()
        prev = r.state
    assert moves > 150 and collisions > 0


def test_camera_mount_and_pose(scene):
    T_bl, T_lo = camera_mount(0.88, pitch_deg=10.0)
    T = base_pose(AgentState(1.0, 2.0, math.pi / 2)) @ T_bl @ T_lo
    np.testing.assert_allclose(T[:3, 3], [1.0, 2.0, 0.88])
    z_axis = T[:3, 2]  # optical axis in the world: along +y (yaw 90 deg), tilted down by 10 deg
    np.testing.assert_allclose(z_axis, [0.0, math.cos(math.radians(10)), -math.sin(math.radians(10))], atol=1e-12)
    np.testing.assert_allclose(T[:3, 0], [1.0, 0.0, 0.0], atol=1e-12)  # image x: to the robot's right
    sim = Simulator(scene, SimConfig(width=64, height=48, noise=False))
    obs = sim.reset()
    assert obs.T_world_cam[2, 3] == pytest.approx(scene.camera.height_m)
    assert obs.rgb.shape == (48, 64, 3) and obs.depth.shape == (48, 64)
    o2, mv = sim.step(Action.TURN_LEFT)
    assert o2.stamp_ns - obs.stamp_ns == sim.config.frame_period_ns and o2.step == 1
