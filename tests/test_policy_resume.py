"""Issue 20: a freshly initialised policy's mean goals are spread over the map (the collapse onto the
robot is fixed in the goal map, old policy files act as before), and `explore train --resume`
continues the model, optimiser, step count, RNG streams and the reward curve."""

from __future__ import annotations

import json
import pickle
from dataclasses import replace

import numpy as np
import pytest
import torch

from lookaround_cli.policy.checkpoint import build_policy, load_policy
from lookaround_cli.policy.config import ExplorerConfig, ObservationConfig, PPOConfig, SensorConfig, PPOTrainConfig
from lookaround_cli.policy.env import ExploreEnv
from lookaround_cli.policy.scenes import parse_scenes
from lookaround_cli.policy.training import policy_kwargs_for, read_log, restore_rng, train

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def observations():
    """Observations along a few random-goal macro-steps in a shifted scene (default window)."""
    env = ExploreEnv(parse_scenes(["shifted:1"]), ExplorerConfig(episode_steps=300), SensorConfig(width=64, height=48))
    obs = [env.reset(seed=0)[0]]
    rng = np.random.default_rng(0)
    for _ in range(12):
        obs.append(env.step(rng.uniform(-1, 1, 2))[0])
    return np.stack(obs)


def _mean_goal_m(kwargs: dict, seed: int, obs: np.ndarray) -> np.ndarray:
    torch.manual_seed(seed)
    pol = build_policy(ObservationConfig(), kwargs)
    a = np.array([pol.predict(o, deterministic=True)[0] for o in obs])
    return a * ObservationConfig().half_extent_m


def test_fresh_policy_mean_goals_are_spread_not_on_the_robot(observations):
    new = [_mean_goal_m(policy_kwargs_for(PPOTrainConfig()), s, observations) for s in range(3)]
    old = [_mean_goal_m({"log_std_init": -1.0}, s, observations) for s in range(3)]
    # the cause: the soft-argmax of a flat goal map is the robot's own cell, whatever the maps show
    assert max(np.median(np.linalg.norm(g, axis=1)) for g in old) < 1.0
    assert max(g.std(axis=0).max() for g in old) < 0.3
    # fixed: metres away from the robot, and moving with the observation
    assert min(np.median(np.linalg.norm(g, axis=1)) for g in new) > 1.5
    assert min(g.std(axis=0).max() for g in new) > 0.8


def test_old_policy_files_keep_their_network():
    pol = load_policy("lookaround")
    assert pol.policy.features_extractor.heat_norm is False
    assert "features_extractor_kwargs" not in pol.meta["policy_kwargs"]


def _cfg(steps: int) -> PPOTrainConfig:
    return PPOTrainConfig(steps=steps, checkpoint_every=40,
                       explorer=ExplorerConfig(goal_interval=8, episode_steps=24, observation=ObservationConfig(size=48, cell_m=0.4)),
                       ppo=PPOConfig(n_steps=4, batch_size=4, n_epochs=1, learning_rate=3e-4),
                       sensor=SensorConfig(width=48, height=36))


def test_resume_continues_model_optimiser_steps_rng_and_curve(tmp_path):
    from stable_baselines3 import PPO

    scenes = parse_scenes(["plain:1@2"])
    run = tmp_path / "run"
    r1 = train(scenes, run, _cfg(60))
    ck = run / "checkpoints"
    first = read_log(run)
    saved = pickle.loads((ck / "rng.pkl").read_bytes())
    m1 = PPO.load(ck / "latest.zip", device="cpu")
    assert m1.num_timesteps > 0 and len(m1.policy.optimizer.state) > 0  # Adam moments are in the checkpoint
    w1 = {k: v.clone() for k, v in m1.policy.state_dict().items()}
    curve1 = json.loads((run / "reward_curve.json").read_text())
    assert [p["frames"] for p in curve1["points"]] == [row["frames"] for row in first]
    # the saved RNG state is what a resumed run starts from
    torch.manual_seed(123)
    assert restore_rng(m1, ck / "rng.pkl", envs=False)
    np.testing.assert_array_equal(torch.get_rng_state().numpy(), saved["torch"].numpy())
    assert len(saved["envs"]) == 1
    r2 = train(scenes, run, _cfg(110), resume=True, command="second")
    assert json.loads((run / "config.json").read_text())["commands"] == [None, "second"]
    rows = read_log(run)
    assert rows[:len(first)] == first and len(rows) > len(first)  # the curve goes on, nothing rewritten
    frames = [row["frames"] for row in rows]
    assert frames == sorted(frames) and frames[len(first)] > first[-1]["frames"]
    assert r2.steps >= 110 > r1.steps
    curve2 = json.loads((run / "reward_curve.json").read_text())
    assert len(curve2["points"]) == len(rows)
    m2 = PPO.load(ck / "latest.zip", device="cpu")
    assert m2.num_timesteps > m1.num_timesteps
    changed = [k for k, v in m2.policy.state_dict().items() if not torch.equal(v, w1[k])]
    assert changed  # it kept training the same model
    assert json.loads((ck / "progress.json").read_text())["frames"] == r2.steps
    assert (run / "reward_curve.png").stat().st_size > 1000


def test_resume_of_a_run_recorded_before_the_fix_keeps_its_network(tmp_path):
    """A run folder whose config predates heat_norm and map_score_threshold resumes as it was trained."""
    scenes = parse_scenes(["plain:1@2"])
    run = tmp_path / "old"
    legacy = replace(_cfg(40), ppo=replace(_cfg(40).ppo, heat_norm=False, log_beta_init=0.0),
                     explorer=replace(_cfg(40).explorer, map_score_threshold=0.0))
    train(scenes, run, legacy)
    conf = json.loads((run / "config.json").read_text())
    del conf["ppo"]["heat_norm"], conf["ppo"]["log_beta_init"], conf["explorer"]["map_score_threshold"]
    (run / "config.json").write_text(json.dumps(conf))
    train(scenes, run, _cfg(70), resume=True)
    conf = json.loads((run / "config.json").read_text())
    assert conf["ppo"]["heat_norm"] is False and conf["explorer"]["map_score_threshold"] == 0.0
    assert load_policy(run / "policy.pt").policy.features_extractor.heat_norm is False
