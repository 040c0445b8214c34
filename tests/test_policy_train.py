"""A short PPO run on a tiny scene: trains end to end on the CPU, checkpoints, resumes, exports, loads."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.policy.checkpoint import load_policy
from lookaround_cli.policy.config import ExplorerConfig, ObservationConfig, PPOConfig, SensorConfig, PPOTrainConfig
from lookaround_cli.policy.goals import LearnedGoals
from lookaround_cli.policy.network import GoalMapExtractor, GoalMapPolicy
from lookaround_cli.policy.scenes import parse_scenes
from lookaround_cli.policy.training import read_log, train

torch.set_num_threads(1)


def _cfg(steps: int) -> PPOTrainConfig:
    return PPOTrainConfig(steps=steps, checkpoint_every=40,
                       explorer=ExplorerConfig(goal_interval=8, episode_steps=24, observation=ObservationConfig(size=48, cell_m=0.4)),
                       ppo=PPOConfig(n_steps=4, batch_size=4, n_epochs=1, learning_rate=3e-4),
                       sensor=SensorConfig(width=48, height=36))


def test_short_ppo_run_saves_resumes_and_loads(tmp_path):
    scenes = parse_scenes(["plain:1@2"])
    run = tmp_path / "run"
    seen = []
    r = train(scenes, run, _cfg(60), progress=lambda d, t: seen.append((d, t)))
    assert r.steps >= 60 and r.episodes >= 2 and not r.stopped_early
    assert seen[-1] == (60, 60)
    for name in ("config.json", "train_log.jsonl", "reward_curve.png", "policy.pt", "summary.json",
                 "checkpoints/latest.zip", "checkpoints/progress.json"):
        assert (run / name).is_file(), name
    rows = read_log(run)
    assert len(rows) == r.episodes and all(np.isfinite(row["return"]) for row in rows)
    assert rows[-1]["steps"] == 24
    with pytest.raises(OutputExistsError):
        train(scenes, run, _cfg(60))
    # resume continues the step count and the log, with the checkpoint's PPO settings and seed
    # whatever the new command line says (PPO.load restores them; the record must match)
    other = replace(_cfg(100), seed=7, ppo=replace(_cfg(100).ppo, learning_rate=1e-2, ent_coef=0.5))
    r2 = train(scenes, run, other, resume=True)
    assert r2.steps >= 100 and len(read_log(run)) == r2.episodes > r.episodes
    conf = json.loads((run / "config.json").read_text())
    assert conf["ppo"]["learning_rate"] == 3e-4 and conf["ppo"]["ent_coef"] == 0.001 and conf["seed"] == 0
    meta = load_policy(run / "policy.pt").meta["train"]
    assert meta["ppo"]["learning_rate"] == 3e-4 and meta["seed"] == 0
    from stable_baselines3 import PPO
    assert PPO.load(run / "checkpoints" / "latest.zip", device="cpu").learning_rate == 3e-4
    bad = replace(_cfg(120), explorer=replace(_cfg(120).explorer, goal_interval=5))
    with pytest.raises(InputError, match="environment settings differ"):
        train(scenes, run, bad, resume=True)
    assert json.loads((run / "checkpoints" / "progress.json").read_text())["frames"] == r2.steps
    with pytest.raises(InputError):
        train(scenes, run, _cfg(50), resume=True)  # already past 50 steps
    # the exported policy and the checkpoint both load and act
    pol = load_policy(run / "policy.pt")
    assert pol.observation.size == 48 and pol.meta["train"]["steps"] == r2.steps
    obs = np.zeros((5, 48, 48), np.uint8)
    a = pol.act(obs)
    assert a.shape == (2,) and np.all(np.abs(a) <= 1.0)
    ck = load_policy(run / "checkpoints" / "latest.zip")
    np.testing.assert_allclose(ck.act(obs), a, atol=1e-5)
    assert isinstance(LearnedGoals(pol, 0.05), LearnedGoals)
    assert (run / "policy.pt").stat().st_size < 2_000_000


def test_policy_network_outputs_a_goal_inside_the_window():
    from gymnasium import spaces

    space = spaces.Box(0, 255, (5, 64, 64), np.uint8)
    ext = GoalMapExtractor(space)
    x = torch.rand(3, 5, 64, 64)
    f = ext(x)
    assert f.shape == (3, 2 + 128) and torch.all(f[:, :2].abs() <= 1.0)
    pol = GoalMapPolicy(space, spaces.Box(-1, 1, (2,), np.float32), lambda _: 1e-4)
    actions, values, logp = pol(torch.rand(2, 5, 64, 64) * 255)
    assert actions.shape == (2, 2) and values.shape == (2, 1) and logp.shape == (2,)
    n = sum(p.numel() for p in pol.parameters())
    assert n < 400_000
