"""PPO training of a goal policy (stable-baselines3) with checkpoints, resume and a reward curve.

Output folder layout (``explore train --out DIR``)::

    config.json                 the resolved TrainConfig, scenes and command
    train_log.jsonl             one line per finished episode: cumulative steps, return, final
                                disagreement, explored area...
    checkpoints/latest.zip      SB3 model with optimiser state (for --resume)
    checkpoints/latest_vecnormalize.pkl   reward-normalisation statistics
    checkpoints/progress.json   steps/episodes done (written last: a checkpoint is complete
                                when its progress.json says so)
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
from lookaround_cli.policy.config import TrainConfig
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


def policy_kwargs_for(cfg: TrainConfig) -> dict[str, Any]:
    """GoalMapPolicy arguments of a config (JSON-serialisable: stored in policy.pt)."""
    return {"log_std_init": float(cfg.ppo.log_std_init)}


def _resumed_config(cfg: TrainConfig, old: dict[str, Any], path: Path) -> TrainConfig:
    """The config a resumed run continues with: the new step budget and run options, the recorded rest.

    The checkpoint holds the PPO hyper-parameters it was trained with (``PPO.load`` restores them),
    and its environments were seeded and rendered as recorded, so PPO, seed and camera come from
    the run's ``config.json``, not from the command line; only the environment must be given again.

    Raises:
        InputError: the environment settings differ from the recorded run.
    """
    from dataclasses import replace

    from lookaround_cli.config_file import apply_to_dataclass

    if "explorer" in old and old["explorer"] != to_jsonable(cfg.explorer):
        raise InputError(f"--resume: the environment settings differ from {path}; use the same options")
    ppo = apply_to_dataclass(cfg.ppo, old.get("ppo") or {}, f"{path} ppo")
    sensor = apply_to_dataclass(cfg.sensor, old.get("sensor") or {}, f"{path} sensor")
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


def save_checkpoint(model: Any, run: Path, frames: int, episodes: int) -> None:
    """Write ``checkpoints/latest.zip`` (+ normalisation stats), then ``progress.json`` last."""
    ck = run / "checkpoints"
    ck.mkdir(parents=True, exist_ok=True)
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


def train(scenes: list[SceneRef], out: Path | str, config: TrainConfig | None = None, resume: bool = False,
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

    cfg = config or TrainConfig()
    run = Path(out)
    ck = run / "checkpoints"
    state = _progress_state(ck / "progress.json") if resume else {}
    if resume and not (ck / "latest.zip").is_file():
        raise InputError(f"--resume: no checkpoint in {ck} (train without --resume first)")
    if not resume and run.exists() and any(run.iterdir()):
        from lookaround_cli.io.output_dir import output_kind, prepare_output_dir

        if not overwrite and output_kind(run) == "explore-train":
            raise OutputExistsError(f"{run}: output exists; choose another --out, pass --resume to continue or --overwrite")
        prepare_output_dir(run, overwrite, ("explore-train",))
        shutil.rmtree(run)
    run.mkdir(parents=True, exist_ok=True)
    if resume and (run / "config.json").is_file():
        cfg = _resumed_config(cfg, json.loads((run / "config.json").read_text()), run / "config.json")
    conf = {"format": "lookaround-explore-train", "command": command, "scenes": [s.key for s in scenes],
            **to_jsonable(cfg)}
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
        raise InputError(f"--resume: {done} steps already done; raise --steps above that to train more")
    if not resume and (run / "train_log.jsonl").exists():
        (run / "train_log.jsonl").unlink()
    cb = _TrainCallback(run, cfg.steps, done, episodes, cfg.checkpoint_every, progress)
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
    save_reward_curve(read_log(run), run / "reward_curve.png",
                      f"PPO, reward '{cfg.explorer.reward.kind}', {len(scenes)} scene(s), {cb.frames} steps")
    venv.close()
    return TrainResult(run, pol, cb.frames, cb.episodes, wall, stopped)


def write_text_atomic(path: Path, text: str) -> None:
    """Small helper for model cards and reports."""
    write_bytes_atomic(path, text.encode())
