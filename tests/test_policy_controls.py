"""The two controls of issue 20 on a small simulator scene: greedy-disagreement picks a goal that views
the top instance from a new bearing (frontier when none is left); untrained follows its network's
goal distribution; both are deterministic per seed; both run as `--policy NAME` and Table I rows."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lookaround_cli.bench.config import _rows_from
from lookaround_cli.policy.config import ExplorerConfig, ObservationConfig, SensorConfig
from lookaround_cli.policy.env import make_sim_explorer
from lookaround_cli.policy.goals import LearnedGoals, make_goal_source, untrained_policy
from lookaround_cli.policy.greedy import GreedyDisagreementGoals
from lookaround_cli.policy.runner import run_episode
from lookaround_cli.policy.config import RewardConfig
from lookaround_cli.policy.scenes import parse_scenes
from lookaround_cli.policy.views import ViewConfig, bearing_sector, seen_sectors

torch.set_num_threads(1)
SENSOR = SensorConfig(width=64, height=48, seed=1)
CFG = ExplorerConfig(goal_interval=10, episode_steps=60)


@pytest.fixture(scope="module")
def explored():
    """An explorer after 60 frontier steps in a small shifted scene (instances in its map)."""
    (ref,) = parse_scenes(["shifted:1"])
    ex = make_sim_explorer(ref.load(None), ref.key, CFG, SENSOR, None)
    run_episode(ex, make_goal_source("frontier"), np.random.default_rng(0), RewardConfig(), seed=0)
    assert len(ex.map.instances()) >= 2
    return ex


def test_seen_sectors_against_hand_geometry():
    c = np.array([[0.0, 0.0], [10.0, 0.0]])
    poses = np.array([[2.0, 0.0, math.pi],        # east of instance 0, looking at it: sector 0
                      [0.0, 2.0, -math.pi / 2],   # north of it, looking south: sector 2 (of 8)
                      [0.0, -2.0, math.pi / 2 + 1.0]])  # south, looking 57 deg away: outside a 79 deg view
    s = seen_sectors(c, poses, ViewConfig())
    assert s[0].tolist() == [True, False, True, False, False, False, False, False]
    assert not s[1].any()  # 8+ m away
    assert bearing_sector(np.array([0.0, math.pi / 4, math.pi, -math.pi / 8 + 1e-6]), 8).tolist() == [0, 1, 4, 0]


def test_greedy_views_the_top_instance_from_a_new_bearing(explored):
    m = explored.map
    g = GreedyDisagreementGoals()
    goal = g.choose(m, explored.pose, np.random.default_rng(0))
    assert goal is not None and g.last["mode"] == "instance"
    scores = m.instance_scores()
    cxy = m.instances().centroid[:, :2]
    # the target is the most disagreed-upon instance that still has a reachable unseen sector
    assert g.last["disagreement"] == pytest.approx(scores.max())
    u = int(np.argmin(np.linalg.norm(cxy - g.last["instance_xy"], axis=1)))
    rel = goal - cxy[u]
    sector = int(bearing_sector(np.array([math.atan2(rel[1], rel[0])]), 8)[0])
    seen = seen_sectors(cxy[u:u + 1], np.asarray(m.trajectory), ViewConfig())[0]
    assert sector == g.last["sector"] and not seen[sector]  # a bearing it has not been seen from
    assert 1.0 <= np.linalg.norm(rel) <= 3.0
    # the goal is a free cell the robot can reach on its own map
    from lookaround_cli.policy.baselines import reachable_distance

    dist, _ = reachable_distance(m.grid, np.array(explored.pose[:2]), g.baseline.planner)
    iy, ix = m.grid.world_to_cell(goal[None])
    assert np.isfinite(dist[iy[0], ix[0]]) and m.grid.free[iy[0], ix[0]]
    # deterministic: a fresh picker on the same map picks the same goal; the same sector is not tried twice
    np.testing.assert_array_equal(GreedyDisagreementGoals().choose(m, explored.pose, np.random.default_rng(5)), goal)
    second = g.choose(m, explored.pose, np.random.default_rng(0))
    assert second is not None and not (g.last.get("instance_xy") is not None and np.allclose(g.last["instance_xy"], cxy[u])
                                       and g.last["sector"] == sector)


def test_greedy_falls_back_to_frontier_when_every_view_is_taken(explored):
    m = explored.map
    g = GreedyDisagreementGoals()
    cxy = m.instances().centroid[:, :2]
    g.tried = [(c.copy(), k) for c in cxy for k in range(8)]
    goal = g.choose(m, explored.pose, np.random.default_rng(0))
    assert g.last["mode"] == "frontier"
    f = make_goal_source("frontier").choose(m, explored.pose, np.random.default_rng(0))
    np.testing.assert_allclose(goal, f)


def test_untrained_is_seeded_and_samples_its_network_distribution(explored):
    a, b, c = untrained_policy(0), untrained_policy(0), untrained_policy(1)
    obs = LearnedGoals(a, 0.05).builder.build(explored.map, explored.pose)
    np.testing.assert_array_equal(a.act(obs), b.act(obs))
    assert not np.allclose(a.act(obs), c.act(obs))
    src = make_goal_source("untrained", grid_cell_m=0.05, deterministic=False)
    assert isinstance(src, LearnedGoals) and src.name == "untrained"
    goals = np.array([src.choose(explored.map, explored.pose, np.random.default_rng(s)) for s in range(200)])
    again = np.array([src.choose(explored.map, explored.pose, np.random.default_rng(s)) for s in range(3)])
    np.testing.assert_array_equal(goals[:3], again)  # the same episode seed, the same goals
    # sampled goals follow the policy's Gaussian around its mean goal (clipped to the window)
    half = ObservationConfig().half_extent_m
    with torch.no_grad():
        t = torch.as_tensor(obs[None]).float() / 255
        dist = a.policy.get_distribution(t)
        mean = dist.distribution.mean.numpy()[0]
        std = dist.distribution.stddev.numpy()[0]
    rel = (goals - np.array(explored.pose[:2])) / half
    inside = np.all(np.abs(rel) < 0.999, axis=1)
    assert inside.sum() > 50
    np.testing.assert_allclose(np.median(rel[inside], axis=0), np.clip(mean, -1, 1), atol=0.25)
    assert std == pytest.approx(np.exp(-1.0), rel=1e-5)


def test_controls_are_policies_and_table_rows():
    assert make_goal_source("greedy-disagreement").name == "greedy-disagreement"
    assert make_goal_source("untrained:3").name == "untrained:3"
    rows = {r.name: r for r in _rows_from(["greedy-disagreement", "untrained", "frontier"])}
    assert rows["greedy-disagreement"].baseline and not rows["greedy-disagreement"].stochastic
    assert rows["untrained"].stochastic and not rows["untrained"].baseline


def test_greedy_episode_is_deterministic_per_seed():
    (ref,) = parse_scenes(["shifted:1"])
    cfg = ExplorerConfig(goal_interval=10, episode_steps=40)
    runs = []
    for _ in range(2):
        ex = make_sim_explorer(ref.load(None), ref.key, cfg, SENSOR, None)
        d = run_episode(ex, make_goal_source("greedy-disagreement"), np.random.default_rng(3), RewardConfig(), seed=3)
        runs.append([x.goal for x in d])
    assert runs[0] == runs[1] and len(runs[0]) >= 2
