"""The gymnasium environment: spaces, reset/step, ground truth only when asked."""

from __future__ import annotations

import numpy as np
import pytest

from lookaround_cli.sim.env import SimEnv
from lookaround_cli.sim.generator import GeneratorConfig, generate_apartment
from lookaround_cli.sim.simulator import SimConfig


@pytest.fixture(scope="module")
def scene():
    return generate_apartment(3, "plain", GeneratorConfig(rooms=4))


def test_env_spaces_and_steps(scene):
    env = SimEnv(scene, SimConfig(width=64, height=48, seed=0), max_steps=5)
    obs, info = env.reset(seed=1)
    assert set(obs) == {"rgb", "depth", "pose"}
    assert env.observation_space.contains(obs)
    assert obs["rgb"].shape == (48, 64, 3) and obs["depth"].dtype == np.float32 and obs["pose"].shape == (4, 4)
    total = 0
    for k in range(5):
        obs, reward, terminated, truncated, info = env.step(1 if k % 2 else 2)
        total += reward
        assert env.observation_space.contains(obs) and isinstance(info["collided"], bool)
    assert truncated and not terminated and total == 0.0
    _, _, terminated, _, _ = env.step(0)
    assert terminated
    # A chosen start pose.
    x, y = scene.nav.sample(np.random.default_rng(0), 0.18, 1)[0]
    _, info = env.reset(options={"state": (x, y, 0.5)})
    assert info["state"][:2] == pytest.approx((x, y)) and env.render().shape == (48, 64, 3)


def test_env_ground_truth_only_when_asked(scene):
    env = SimEnv(scene, SimConfig(width=64, height=48), ground_truth=True)
    obs, _ = env.reset(seed=0)
    assert {"instance", "semantic"} <= set(obs) and env.observation_space.contains(obs)
    from gymnasium.utils.env_checker import check_env

    check_env(SimEnv(scene, SimConfig(width=32, height=24), max_steps=10), skip_render_check=True)
