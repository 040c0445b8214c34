"""PPO training of a goal policy (stable-baselines3) with checkpoints, resume and a reward curve.

Output folder layout (``explore train --out DIR``)::

    config.json                 the resolved PPOTrainConfig, scenes, the command and every command
                                that ran in the folder (``commands``: the first run, then each --resume)
    train_log.jsonl             one line per finished episode: cumulative steps, return, final
                                disagreement, explored area...
    checkpoints/latest.zip      SB3 model with optimiser state (for --resume)
    checkpoints/latest_vecnormalize.pkl   reward-normalisation statistics
    checkpoints/rng.pkl         Python/NumPy/torch and environment RNG state (a resumed run
                                continues the random streams instead of restarting them)
    checkpoints/progress.json   steps/episodes done (written last: a checkpoint is complete
                                when its progress.json says so)
    reward_curve.json           the curve's points (steps, return, disagreement...), all runs so far
    reward_curve.png            episode return and explored area against steps
    policy.pt                   the exported policy (see :mod:`.checkpoint`)
    summary.json                wall time, steps, episodes, throughput, cache statistics

Steps are counted in environment steps (actions), as the paper counts them; one PPO timestep is
one macro-step (a goal, up to ``goal_interval`` actions).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from lookaround_cli.config_file import to_jsonable
from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.io.atomic import write_bytes_atomic, write_json_atomic
from lookaround_cli.policy.checkpoint import export_policy
from lookaround_cli.policy.config import PPOTrainConfig
from lookaround_cli.policy.scenes import SceneRef

Progress = Callable[[int, int], None]


@dataclass
class TrainResult:
    """What a training run produced.

    Attributes:
        out: the run folder.
        policy: the exported policy file.
        steps: environment steps done (including earlier runs when resumed).
        episodes: episodes finished.
        wall_s: wall time of this invocation (s).
        stopped_early: the run was interrupted (checkpoint written, resumable).
    """

    out: Path
    policy: Path
    steps: int
    episodes: int
    wall_s: float
    stopped_early: bool = False


def policy_kwargs_for(cfg: PPOTrainConfig) -> dict[str, Any]:
    """GoalMapPolicy arguments of a config (JSON-serialisable: stored in policy.pt).

    New runs use the standardised goal map (``heat_norm``, see :mod:`.network`), which keeps a
    fresh policy's mean goals spread over the map instead of on the robot.
    """
    return {"log_std_init": float(cfg.ppo.log_std_init),
            "features_extractor_kwargs": {"heat_norm": bool(cfg.ppo.heat_norm), "log_beta_init": float(cfg.ppo.log_beta_init)}}


#: Explorer keys added after runs were recorded, with the value that reproduces what those runs did.
LEGACY_EXPLORER: dict[str, Any] = {"map_score_threshold": 0.0}


def _with_defaults(old: Any, new: Any) -> Any:
    """``old`` with the keys it lacks (at any depth) taken from ``new`` (keys added since it was recorded)."""
    if isinstance(old, dict) and isinstance(new, dict):
        return {**new, **{k: _with_defaults(v, new.get(k)) for k, v in old.items()}}
    return old


def _resumed_config(cfg: PPOTrainConfig, old: dict[str, Any], path: Path) -> PPOTrainConfig:
    """The config a resumed run continues with: the new step budget and run options, the recorded rest.

    The checkpoint holds the PPO hyper-parameters it was trained with (``PPO.load`` restores them),
    and its environments were seeded and rendered as recorded, so PPO, seed and camera come from
    the run's ``config.json``, not from the command line; only the environment must be given again.

    Raises:
        InputError: the environment settings differ from the recorded run.
    """
    from dataclasses import replace

    from lookaround_cli.config_override import override

    if "explorer" in old:
        legacy = {k: v for k, v in LEGACY_EXPLORER.items() if k not in old["explorer"]}
        if legacy:  # recorded before these keys: the run continues as it was trained
            cfg = replace(cfg, explorer=replace(cfg.explorer, **legacy))
        if _with_defaults(old["explorer"], to_jsonable(cfg.explorer)) != to_jsonable(cfg.explorer):
            raise InputError(f"`resume=True`: the environment settings differ from {path}; use the same options")
    old_ppo = dict(old.get("ppo") or {})
    if old_ppo and "heat_norm" not in old_ppo:  # recorded before the goal-map fix: its network has raw logits
        old_ppo.update(heat_norm=False, log_beta_init=0.0)
    ppo = override(cfg.ppo, old_ppo, f"{path} ppo")
    sensor = override(cfg.sensor, old.get("sensor") or {}, f"{path} sensor")
    return replace(cfg, ppo=ppo, sensor=sensor, seed=int(old.get("seed", cfg.seed)))


def _progress_state(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}


class _TrainCallback:
    """Counts environment steps, logs episodes, checkpoints, stops at the step budget."""

    def __init__(self, run: Path, total: int, done: int, episodes: int, every: int, progress: Progress | None) -> None:
        from stable_baselines3.common.callbacks import BaseCallback

        outer = self

        class _CB(BaseCallback):
            def _on_training_start(self) -> None:
                if outer.rng_path is not None:  # after learn()'s reseeded first reset: continue the saved streams
                    restore_rng(self.model, outer.rng_path)

            def _on_step(self) -> bool:
                return outer.on_step(self.locals, self.model)

        self.cb = _CB()
        self.run, self.total, self.frames, self.episodes = run, int(total), int(done), int(episodes)
        self.every = max(int(every), 1)
        self.next_ckpt = (self.frames // self.every + 1) * self.every
        self.progress = progress
        self.log_path = run / "train_log.jsonl"
        self.t0 = time.time()
        self.hit_rate: float | None = None
        self.rng_path: Path | None = None

    def on_step(self, loc: dict, model: Any) -> bool:
        for info in loc.get("infos", []):
            self.frames += int(info.get("frames", 0))
            if "episode_metrics" in info:
                self.episodes += 1
                ep = info.get("episode", {})
                row = {"frames": self.frames, "episode": self.episodes, "return": float(ep.get("r", float("nan"))),
                       "macro_steps": int(ep.get("l", 0)), "wall_s": round(time.time() - self.t0, 2),
                       **{k: (round(v, 4) if isinstance(v, float) else v) for k, v in info["episode_metrics"].items()}}
                with open(self.log_path, "a") as f:
                    f.write(json.dumps(row) + "\n")
        if self.progress is not None:
            self.progress(min(self.frames, self.total), self.total)
        if self.frames >= self.next_ckpt:
            save_checkpoint(model, self.run, self.frames, self.episodes)
            self.next_ckpt = (self.frames // self.every + 1) * self.every
        return self.frames < self.total


def _rng_state(model: Any) -> dict[str, Any]:
    """The random state a resumed run continues from: Python, NumPy, torch and the environments'."""
    import random

    import numpy as np
    import torch

    st: dict[str, Any] = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    try:
        st["envs"] = model.get_env().get_attr("np_random")
    except Exception:  # noqa: BLE001 - an environment without a generator resumes from its seed
        pass
    return st


def restore_rng(model: Any, path: Path, envs: bool = True) -> bool:
    """Load ``checkpoints/rng.pkl`` (written with the checkpoint) into the global and environment RNGs.

    Returns:
        Whether a state was there.
    """
    import pickle
    import random

    import numpy as np
    import torch

    if not path.is_file():
        return False
    st = pickle.loads(path.read_bytes())
    random.setstate(st["python"])
    np.random.set_state(st["numpy"])
    torch.set_rng_state(st["torch"])
    if envs and "envs" in st:
        env = model.get_env()
        for i, g in enumerate(st["envs"]):
            env.set_attr("np_random", g, indices=[i])
            env.set_attr("_seeded", True, indices=[i])
    return True


def save_checkpoint(model: Any, run: Path, frames: int, episodes: int) -> None:
    """Write ``checkpoints/latest.zip`` (+ normalisation stats, RNG state), then ``progress.json`` last."""
    import pickle

    ck = run / "checkpoints"
    ck.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(ck / "rng.pkl", pickle.dumps(_rng_state(model)))
    tmp = ck / f".latest.partial-{os.getpid()}.zip"
    model.save(tmp)
    os.replace(tmp, ck / "latest.zip")
    env = model.get_env()
    from stable_baselines3.common.vec_env import VecNormalize

    if isinstance(env, VecNormalize):
        tmpn = ck / f".latest_vecnormalize.partial-{os.getpid()}.pkl"
        env.save(str(tmpn))
        os.replace(tmpn, ck / "latest_vecnormalize.pkl")
    write_json_atomic(ck / "progress.json", {"frames": int(frames), "episodes": int(episodes), "time": time.time()})


def read_log(run: Path) -> list[dict]:
    """Episode rows of ``train_log.jsonl``."""
    p = Path(run) / "train_log.jsonl"
    if not p.is_file():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def reward_curve_points(rows: list[dict], reward_kind: str) -> dict[str, Any]:
    """The reward curve as JSON: one point per finished episode (all runs of a resumed folder)."""
    keys = ("frames", "return", "disagreement", "explored_m2", "instances")
    return {"reward": reward_kind, "x": "frames (environment steps, cumulative)",
            "points": [{k: r[k] for k in keys if k in r} for r in rows]}


def train(scenes: list[SceneRef], out: Path | str, config: PPOTrainConfig | None = None, resume: bool = False,
          overwrite: bool = False, progress: Progress | None = None, scene_cache_dir: str | None = None,
          command: str | None = None) -> TrainResult:
    """Train a goal policy with PPO.

    Args:
        scenes: training scenes.
        out: run folder.
        config: settings (defaults: the paper's PPO settings).
        resume: continue from ``out/checkpoints/latest.zip``.
        overwrite: replace an existing run folder (without ``resume``).
        progress: ``progress(steps_done, steps_total)`` callback.
        scene_cache_dir: folder keeping generated scenes between runs.
        command: the command line (recorded in config.json and the policy file).

    Returns:
        A summary; ``stopped_early`` after Ctrl-C (a checkpoint is written first).

    Raises:
        InputError: bad settings or nothing to resume; OutputExistsError: ``out`` exists.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from lookaround_cli.policy.env import make_vec_env
    from lookaround_cli.policy.network import GoalMapPolicy
    from lookaround_cli.policy.pictures import save_reward_curve

    cfg = config or PPOTrainConfig()
    run = Path(out)
    ck = run / "checkpoints"
    state = _progress_state(ck / "progress.json") if resume else {}
    if resume and not (ck / "latest.zip").is_file():
        raise InputError(f"`resume=True`: no checkpoint in {ck} (train without `resume=True` first)")
    if not resume and run.exists() and any(run.iterdir()):
        from lookaround_cli.io.output_dir import output_kind, prepare_output_dir

        if not overwrite and output_kind(run) == "explore-train":
            raise OutputExistsError(f"{run}: output exists; choose another `out`, pass `resume=True` to continue or `overwrite=True`")
        prepare_output_dir(run, overwrite, ("explore-train",))
        shutil.rmtree(run)
    run.mkdir(parents=True, exist_ok=True)
    history: list[Any] = []
    if resume and (run / "config.json").is_file():
        old_conf = json.loads((run / "config.json").read_text())
        cfg = _resumed_config(cfg, old_conf, run / "config.json")
        history = list(old_conf.get("commands") or [old_conf.get("command")])
    conf = {"format": "lookaround-explore-train", "command": command, "commands": [*history, command],
            "scenes": [s.key for s in scenes], **to_jsonable(cfg)}
    write_json_atomic(run / "config.json", conf)

    torch.set_num_threads(max(int(cfg.threads), 1))
    venv = make_vec_env(scenes, cfg.explorer, cfg.sensor, cfg.envs, cfg.vec, scene_cache_dir)
    venv = VecMonitor(venv)
    p = cfg.ppo
    if resume:
        norm_path = ck / "latest_vecnormalize.pkl"
        if p.normalize_reward and norm_path.is_file():
            venv = VecNormalize.load(str(norm_path), venv)
        elif p.normalize_reward:
            venv = VecNormalize(venv, norm_obs=False, norm_reward=True, gamma=p.gamma)
        model = PPO.load(ck / "latest.zip", env=venv, device="cpu")
    else:
        if p.normalize_reward:
            venv = VecNormalize(venv, norm_obs=False, norm_reward=True, gamma=p.gamma)
        model = PPO(GoalMapPolicy, venv, learning_rate=p.learning_rate, n_steps=p.n_steps, batch_size=p.batch_size,
                    n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda, clip_range=p.clip_range,
                    ent_coef=p.ent_coef, vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm,
                    policy_kwargs=policy_kwargs_for(cfg), seed=cfg.seed, device="cpu", verbose=0)
    done = int(state.get("frames", 0))
    episodes = int(state.get("episodes", 0))
    if resume and done >= cfg.steps:
        raise InputError(f"`resume=True`: {done} steps already done; raise explore_train.steps above that to train more")
    if not resume and (run / "train_log.jsonl").exists():
        (run / "train_log.jsonl").unlink()
    cb = _TrainCallback(run, cfg.steps, done, episodes, cfg.checkpoint_every, progress)
    if resume:
        cb.rng_path = ck / "rng.pkl"
    t0 = time.time()
    stopped = False
    try:
        model.learn(total_timesteps=max(cfg.steps - done, 1), callback=cb.cb, reset_num_timesteps=not resume,
                    progress_bar=False)
    except KeyboardInterrupt:
        stopped = True
    wall = time.time() - t0
    save_checkpoint(model, run, cb.frames, cb.episodes)
    stats: dict[str, Any] = {}
    try:
        stats = {"cache": venv.env_method("cache_stats")}
    except Exception:  # noqa: BLE001 - statistics are best effort
        pass
    prev_wall = 0.0
    if resume and (run / "summary.json").is_file():
        prev_wall = float(json.loads((run / "summary.json").read_text()).get("wall_s_total", 0.0))
    summary = {"steps": cb.frames, "episodes": cb.episodes, "wall_s": round(wall, 1), "wall_s_total": round(prev_wall + wall, 1),
               "steps_per_s": round((cb.frames - done) / max(wall, 1e-9), 2), "stopped_early": stopped,
               "scenes": [s.key for s in scenes], **stats}
    write_json_atomic(run / "summary.json", summary)
    train_meta = {"command": command, "scenes": [s.key for s in scenes], "steps": cb.frames, "episodes": cb.episodes,
                  "wall_s_total": summary["wall_s_total"], "ppo": to_jsonable(cfg.ppo), "seed": cfg.seed,
                  "sensor": to_jsonable(cfg.sensor)}
    pol = export_policy(cast(GoalMapPolicy, model.policy), cfg.explorer.observation, run / "policy.pt", policy_kwargs_for(cfg),
                        to_jsonable(cfg.explorer), train_meta)
    rows = read_log(run)
    save_reward_curve(rows, run / "reward_curve.png",
                      f"PPO, reward '{cfg.explorer.reward.kind}', {len(scenes)} scene(s), {cb.frames} steps")
    write_json_atomic(run / "reward_curve.json", reward_curve_points(rows, cfg.explorer.reward.kind))
    venv.close()
    return TrainResult(run, pol, cb.frames, cb.episodes, wall, stopped)


def write_text_atomic(path: Path, text: str) -> None:
    """Small helper for model cards and reports."""
    write_bytes_atomic(path, text.encode())
