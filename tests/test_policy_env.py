"""Look Around environment: gymnasium contract, macro-step budget, no ground truth in observations,
rewards, the per-view detection cache."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lookaround_cli.core.robot import AgentState
from lookaround_cli.policy.baselines import FrontierGoals
from lookaround_cli.policy.config import ExplorerConfig, ObservationConfig, RewardConfig, SensorConfig
from lookaround_cli.policy.detectors import ViewCache
from lookaround_cli.policy.env import ExploreEnv, make_sim_explorer
from lookaround_cli.policy.observation import CHANNELS, ObservationBuilder
from lookaround_cli.policy.scenes import SceneRef, parse_scenes

SENSOR = SensorConfig(width=64, height=48, seed=3)
SMALL = ExplorerConfig(goal_interval=10, episode_steps=30, observation=ObservationConfig(size=64, cell_m=0.3))


@pytest.fixture(scope="module")
def tiny() -> SceneRef:
    (ref,) = parse_scenes(["plain:1@2"])
    return ref


def test_check_env_and_spaces(tiny):
    cfg = replace(SMALL, episode_steps=20)
    env = ExploreEnv([tiny], cfg, SENSOR)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert obs.shape == (len(CHANNELS), 64, 64) and obs.dtype == np.uint8
    assert env.observation_space.contains(obs) and env.action_space.shape == (2,)
    frames, done = 0, False
    while not done:
        obs, r, term, trunc, info = env.step(np.array([0.5, -0.5], np.float32))
        frames += info["frames"]
        done = term or trunc
    assert frames == cfg.episode_steps and "episode_metrics" in info
    assert env.render() is None or env.render().dtype == np.uint8


def test_macro_step_respects_the_step_budget(tiny):
    cfg = replace(SMALL, episode_steps=25)
    ex = make_sim_explorer(tiny.load(), tiny.key, cfg, SENSOR, None)
    ex.reset(seed=0)
    far = ex.state.xy + np.array([30.0, 0.0])
    sizes = []
    while not ex.done:
        ms = ex.drive(far if len(sizes) % 2 == 0 else None)
        sizes.append(ms.steps)
        assert 1 <= ms.steps <= cfg.goal_interval
        if ms.goal is None:
            assert ms.steps == 1 and ms.status == "no-goal"
    assert ex.steps == sum(sizes) == cfg.episode_steps
    assert ex.drive(far).steps == 0  # the episode is over: nothing more is driven
    assert len(ex.map.trajectory) == cfg.episode_steps + 1


def _without_instance(scene, iid: int):
    """The same scene with one object's triangles removed (navigable floor recomputed)."""
    from lookaround_cli.sim.navigation import compute_nav_grid

    keep = scene.tri_instance != iid
    insts = {k: v for k, v in scene.instances.items() if k != iid}
    out = replace(scene, triangles=scene.triangles[keep], tri_instance=scene.tri_instance[keep],
                  tri_material=scene.tri_material[keep], instances=insts, meta=dict(scene.meta, removed=iid))
    nav = scene.nav
    out.nav = compute_nav_grid(out.vertices, out.triangles, scene.floor_z, nav.cell_m, nav.step_m, nav.height_m)
    return out


def _rollout(scene, key: str, start: AgentState):
    """Frontier-driven episode; observations at each decision point and the instances ever seen."""
    cfg = replace(SMALL, episode_steps=40)
    seen: set[int] = set()
    ex = make_sim_explorer(scene, key, cfg, SENSOR, None, on_frame=lambda f: seen.update(np.unique(f.ground_truth.instance).tolist()))
    builder = ObservationBuilder(cfg.observation, cfg.occupancy.cell_m)
    picker = FrontierGoals()
    ex.reset(start, seed=11)
    rng = np.random.default_rng(0)
    obs = []
    while not ex.done:
        obs.append(builder.build(ex.map, ex.pose))
        ex.drive(picker.pick(ex.map.grid, ex.state.xy, rng))
    obs.append(builder.build(ex.map, ex.pose))
    return obs, seen, np.asarray(ex.map.trajectory)[:, :2]


def test_observation_has_no_ground_truth_channel(tiny):
    """Two scenes that differ only where the robot has not looked give identical observations."""
    a = tiny.load()
    xy = a.nav.sample(np.random.default_rng(5), 0.18, 1)[0]
    start = AgentState(float(xy[0]), float(xy[1]), 0.3)
    obs_a, seen, path = _rollout(a, "same-place", start)
    unseen = [i for i, inst in a.instances.items() if i not in seen and inst.category not in ("wall", "floor", "ceiling")]
    assert unseen, "every object was seen; the test needs a longer scene"
    centre = {i: a.vertices[a.triangles[a.tri_instance == i].reshape(-1)][:, :2].mean(0) for i in unseen}
    far = max(unseen, key=lambda i: np.min(np.linalg.norm(path - centre[i], axis=1)))
    half = SMALL.observation.half_extent_m
    assert np.all(np.abs(centre[far] - start.xy) < half), "the removed object must lie inside the observation window"
    b = _without_instance(a, far)
    assert not np.array_equal(a.nav.traversable, b.nav.traversable) or len(b.triangles) < len(a.triangles)
    obs_b, _, _ = _rollout(b, "same-place", start)
    assert len(obs_a) == len(obs_b)
    for oa, ob in zip(obs_a, obs_b):
        np.testing.assert_array_equal(oa, ob)


def test_goal_action_round_trip_and_window():
    cfg = ObservationConfig(size=64, cell_m=0.15)
    b = ObservationBuilder(cfg, 0.05)
    pose = (1.0, -2.0, 0.5)
    for a in ([0, 0], [1, -1], [0.25, 0.5]):
        g = b.goal_from_action(np.array(a), pose)
        np.testing.assert_allclose(b.action_from_goal(g, pose), a, atol=1e-6)
    np.testing.assert_allclose(b.goal_from_action(np.array([1.0, 0.0]), pose), [1.0 + 64 * 0.15 / 2, -2.0])
    np.testing.assert_allclose(b.goal_from_action(np.array([5.0, -5.0]), pose), b.goal_from_action(np.array([1, -1]), pose))
    with pytest.raises(ValueError):
        ObservationBuilder(ObservationConfig(cell_m=0.12), 0.05)


def test_rewards_telescope_to_the_final_potential(tiny):
    from lookaround_cli.policy.rewards import RewardTracker

    picker = FrontierGoals()
    for kind in ("disagreement", "coverage", "seal", "curiosity"):
        cfg = replace(SMALL, reward=RewardConfig(kind=kind), episode_steps=20)
        ex = make_sim_explorer(tiny.load(), tiny.key, cfg, SENSOR, None)
        ex.reset(seed=2)
        tracker = RewardTracker(cfg.reward)
        tracker.reset(ex.map)
        p0 = tracker.potential(ex.map)
        rewards, rng = [], np.random.default_rng(0)
        while not ex.done:
            ex.drive(picker.pick(ex.map.grid, ex.state.xy, rng))
            rewards.append(tracker.reward(ex.map))
        assert sum(rewards) == pytest.approx(cfg.reward.resolved_scale * (tracker.potential(ex.map) - p0), rel=1e-9, abs=1e-9)
    m = ex.map.metrics()
    assert m["explored_m2"] > 1.0 and m["path_m"] > 0.5


def test_view_cache_makes_revisits_free(tiny):
    cache = ViewCache(100)
    cfg = replace(SMALL, episode_steps=12)
    ex = make_sim_explorer(tiny.load(), tiny.key, cfg, SENSOR, cache)
    xy = tiny.load().nav.sample(np.random.default_rng(1), 0.18, 1)[0]
    start = AgentState(float(xy[0]), float(xy[1]), 0.0)  # headings on cache-bin centres
    ex.reset(start, seed=4)
    for _ in range(12):  # turn on the spot: 12 x 30 degrees = back to the first views
        ex.drive(None)
    assert ex.timing.detector_runs == 12  # 13 frames, the last one is the first view again
    assert cache.hits == 1 and cache.misses == 12
    # a second episode from the same start costs no detector run at all
    ex.reset(start, seed=4)
    for _ in range(11):
        ex.drive(None)
    assert ex.timing.detector_runs == 12
