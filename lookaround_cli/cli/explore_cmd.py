"""``lookaround explore``: argument handling only (the work is in ``lookaround_cli.policy``)."""

from __future__ import annotations

import json
import shlex
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import typer
from rich.table import Table

from lookaround_cli.cli.app import app, on_interrupt
from lookaround_cli.cli.progress import console, progress_bar
from lookaround_cli.errors import InputError

if TYPE_CHECKING:
    from lookaround_cli.policy.goals import GoalSource

explore_app = typer.Typer(help="Look Around: train, run, evaluate and replay exploration goal policies.", no_args_is_help=True)
app.add_typer(explore_app, name="explore")

_DET_HELP = "Detections while exploring: gt-noisy (simulator masks with view-dependent class noise) or a detector checkpoint."
_POLICY_HELP = ("Goal policy: a policy .pt, a training folder, 'lookaround' (the bundled one), random-goals, frontier, "
                "greedy-disagreement or untrained[:SEED] (the network with random weights).")


def _command() -> str:
    return "lookaround " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def _explorer_config(goal_interval: int, episode_steps: int, reward: str, detector: str, cache: bool,
                     replan_every: int, config_file: Optional[Path]):
    from lookaround_cli.config_file import load_config_file
    from lookaround_cli.config_override import override
    from lookaround_cli.policy.config import DetectorConfig, ExplorerConfig, ObservationConfig, RewardConfig

    base = ExplorerConfig(goal_interval=goal_interval, episode_steps=episode_steps, replan_every=replan_every,
                          reward=RewardConfig(kind=reward), observation=ObservationConfig(),
                          detector=DetectorConfig(spec=detector, cache=cache))
    # nested [explore.detector] / [explore.reward] / [explore.observation] tables merge into these
    return override(base, load_config_file(config_file, "explore"), str(config_file or "[explore]"))


def _not_input(out: Path, *inputs) -> None:
    """Refuse an --out that is, holds or lies inside an input (scene folders, policies, config...)."""
    from lookaround_cli.io.output_dir import check_not_input

    check_not_input(out, [Path(p) for p in inputs if p is not None])


def _returning(src: "GoalSource") -> "Callable[[], GoalSource]":
    """A factory that hands out ``src`` (bound now, not when the loop that builds factories ends)."""
    return lambda: src


def _prepare_report(out: Path, kind: str, inputs: list, inside_ok: Sequence[Path] = ()) -> None:
    """An --out folder a rerun regenerates: new, empty or one of ``kind``; never an input."""
    from lookaround_cli.io.output_dir import prepare_output_dir

    prepare_output_dir(out, False, (kind,), inputs=[Path(p) for p in inputs if p is not None], inside_ok=inside_ok,
                       replace_own=True)


def _table(title: str, rows: dict) -> None:
    t = Table(title=title, show_header=False)
    for k, v in rows.items():
        t.add_row(str(k), v if isinstance(v, str) else json.dumps(v))
    console.print(t)


@explore_app.command("train")
def train_cmd(
    scenes: list[str] = typer.Option(..., "--scenes", help="Training scenes: folders or specs like source:1-8 (repeatable)."),
    steps: int = typer.Option(250_000, min=1, help="Environment steps (actions) to train for (the paper: 250k)."),
    out: Path = typer.Option(..., "--out", "-o", help="Run folder (e.g. policies/NAME): checkpoints, log, curve, policy.pt."),
    reward: str = typer.Option("disagreement", help="Reward: disagreement (the paper's Look Around), view-change (entropy gained by instances re-observed from a new bearing), coverage, seal or curiosity."),
    detector: str = typer.Option("gt-noisy", help=_DET_HELP),
    envs: int = typer.Option(1, min=1, help="Environments collecting experience."),
    vec: str = typer.Option("dummy", help="dummy (one process) or subproc (one process per environment)."),
    lr: float = typer.Option(2.5e-5, help="Adam learning rate (the paper: 2.5e-5)."),
    gamma: float = typer.Option(0.99, help="Discount per goal (the paper: 0.99)."),
    ent_coef: float = typer.Option(0.001, help="Entropy coefficient (the paper: 0.001)."),
    vf_coef: float = typer.Option(0.5, help="Value-loss coefficient (the paper: 0.5)."),
    n_steps: int = typer.Option(64, min=2, help="Goals collected per environment between PPO updates."),
    batch_size: int = typer.Option(32, min=2, help="PPO minibatch size."),
    epochs: int = typer.Option(4, min=1, help="PPO epochs per update."),
    goal_interval: int = typer.Option(20, min=1, help="Most steps spent on one goal (the paper: 20)."),
    episode_steps: int = typer.Option(300, min=1, help="Steps per episode (the paper: 300)."),
    replan_every: int = typer.Option(3, min=1, help="Planner recomputes its path every this many steps."),
    width: int = typer.Option(128, help="Simulated image width (px)."),
    height: int = typer.Option(96, help="Simulated image height (px)."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Detect every frame (no per-view detection cache)."),
    no_reward_norm: bool = typer.Option(False, "--no-reward-norm", help="Use raw rewards (no running normalisation)."),
    checkpoint_every: int = typer.Option(5000, min=1, help="Environment steps between checkpoints."),
    seed: int = typer.Option(0, help="Seed of PPO, scenes, start poses and sensor noise."),
    threads: int = typer.Option(1, min=1, help="Torch threads."),
    scene_cache: Optional[Path] = typer.Option(None, help="Folder keeping generated scenes between runs."),
    config: Optional[Path] = typer.Option(None, help="TOML/JSON with [explore] settings (observation, reward, detector...)."),
    resume: bool = typer.Option(False, help="Continue from OUT/checkpoints/latest.zip."),
    overwrite: bool = typer.Option(False, help="Replace an existing run folder."),
) -> None:
    """Train a goal policy with PPO (one step = one goal; reward summed over its steps)."""
    from lookaround_cli.policy.config import PPOConfig, SensorConfig, PPOTrainConfig
    from lookaround_cli.policy.scenes import parse_scenes
    from lookaround_cli.policy.training import train

    _not_input(out, *scenes, detector, config, scene_cache)
    refs = parse_scenes(scenes)
    ex = _explorer_config(goal_interval, episode_steps, reward, detector, not no_cache, replan_every, config)
    ppo = PPOConfig(learning_rate=lr, gamma=gamma, ent_coef=ent_coef, vf_coef=vf_coef, n_steps=n_steps,
                    batch_size=batch_size, n_epochs=epochs, normalize_reward=not no_reward_norm)
    cfg = PPOTrainConfig(steps=steps, envs=envs, vec=vec, checkpoint_every=checkpoint_every, seed=seed, threads=threads,
                      ppo=ppo, explorer=ex, sensor=SensorConfig(width=width, height=height, seed=seed))
    with progress_bar("train", unit="steps") as update:
        r = train(refs, out, cfg, resume=resume, overwrite=overwrite, progress=update,
                  scene_cache_dir=str(scene_cache) if scene_cache else None, command=_command())
    _table(f"train → {r.out}", {"steps": r.steps, "episodes": r.episodes, "wall s": round(r.wall_s, 1),
                                "policy": str(r.policy), "reward curve": str(r.out / "reward_curve.png"),
                                "interrupted (resume with --resume)": r.stopped_early})
    if r.stopped_early:  # Ctrl-C: the checkpoint is written; exit as an interrupted command does
        on_interrupt(f"the training state is kept in {r.out / 'checkpoints'}; rerun with --resume to continue")
        raise typer.Exit(130)


def _sim_config(seed: int, no_noise: bool, width: int, height: int):
    from lookaround_cli.sim.simulator import SimConfig

    if width < 8 or height < 8 or width > 4096 or height > 4096:
        raise InputError(f"--width/--height {width}x{height} must be within 8..4096")
    return SimConfig(width=width, height=height, noise=not no_noise, seed=seed)


@explore_app.command("run")
def run_cmd(
    scene: str = typer.Option(..., "--scene", help="Scene folder or spec (e.g. target:100)."),
    policy: str = typer.Option("lookaround", help=_POLICY_HELP),
    steps: int = typer.Option(300, min=1, help="Actions to take (frames = steps + 1)."),
    out: Path = typer.Option(..., "--out", "-o", help="Output log: ROS 2 bag directory, or dataset folder with --format dataset."),
    fmt: str = typer.Option("ros2", "--format", help="ros2 (MCAP bag + ground_truth.json) or dataset (as `sim record`)."),
    compressed: bool = typer.Option(False, help="Colour as JPEG CompressedImage instead of raw rgb8."),
    detector: str = typer.Option("gt-noisy", help=_DET_HELP),
    goal_interval: int = typer.Option(20, min=1, help="Most steps spent on one goal."),
    replan_every: int = typer.Option(3, min=1, help="Planner recomputes its path every this many steps."),
    stochastic: bool = typer.Option(False, help="Sample goals from a learned policy instead of taking the mean."),
    seed: int = typer.Option(0, help="Seed of start pose, noise and random goals."),
    no_noise: bool = typer.Option(False, "--no-noise", help="Noise-free colour and depth."),
    width: int = typer.Option(320, help="Image width (px)."),
    height: int = typer.Option(240, help="Image height (px)."),
    start: Optional[str] = typer.Option(None, help="Start pose 'x,y,yaw' (m, m, rad); default random."),
    scene_cache: Optional[Path] = typer.Option(None, help="Folder keeping generated scenes."),
    config: Optional[Path] = typer.Option(None, help="TOML/JSON with [explore] settings."),
    overwrite: bool = typer.Option(False, help="Replace an existing output."),
) -> None:
    """Explore a simulated scene with a goal policy and write a robot log (like `sim record`) plus pictures."""
    from lookaround_cli.policy.goals import make_goal_source
    from lookaround_cli.policy.runner import run_online
    from lookaround_cli.policy.scenes import parse_scenes

    _not_input(out, scene, policy, detector, config, scene_cache)
    refs = parse_scenes([scene])
    if len(refs) != 1:
        raise InputError(f"--scene {scene}: names {len(refs)} scenes; give one")
    st: tuple[float, float, float] | None = None
    if start:
        try:
            x, y, yaw = (float(v) for v in start.split(","))
            st = (x, y, yaw)
        except ValueError:  # not numbers, or not three of them
            raise InputError(f"--start {start!r}: expected 'x,y,yaw'") from None
    ex = _explorer_config(goal_interval, steps, "disagreement", detector, True, replan_every, config)
    sc = refs[0].load(scene_cache)
    scfg = _sim_config(seed, no_noise, width, height)
    src = make_goal_source(policy, scfg.agent.radius_m, scfg.agent.turn_deg, ex.occupancy.cell_m, not stochastic)
    _check_obs(src, ex)
    with progress_bar("explore", unit="steps") as update:
        s = run_online(sc, refs[0].key, out, src, ex, scfg, fmt, compressed, overwrite, st, progress=update)
    _table(f"explore run → {out}", {"policy": s["policy"], "frames": s["frames"], "goals": s["goals"],
                                     "disagreement (sum of H)": round(s["disagreement"], 1), "explored m2": round(s["explored_m2"], 1),
                                     "instances": s["instances"], "pictures": str(Path(out) / "explore")})


def _check_obs(src, ex) -> None:
    """Warn when a learned policy was trained with other map settings."""
    from lookaround_cli.policy.goals import LearnedGoals

    if isinstance(src, LearnedGoals):
        trained = src.policy.meta.get("explorer", {})
        gi = trained.get("goal_interval")
        if gi is not None and gi != ex.goal_interval:
            console.print(f"[yellow]note:[/] the policy was trained with --goal-interval {gi}, running with {ex.goal_interval}")


@explore_app.command("eval")
def eval_cmd(
    scenes: list[str] = typer.Option(..., "--scenes", help="Evaluation scenes: folders or specs like target:100-104 (repeatable)."),
    policy: list[str] = typer.Option(["lookaround", "random-goals", "frontier"], "--policy", help=_POLICY_HELP + " Repeatable."),
    episodes: int = typer.Option(2, min=1, help="Episodes per scene and policy."),
    out: Path = typer.Option(..., "--out", "-o", help="Folder for evaluation.json and evaluation.md."),
    detector: str = typer.Option("gt-noisy", help=_DET_HELP),
    steps: int = typer.Option(300, min=1, help="Steps per episode."),
    goal_interval: int = typer.Option(20, min=1, help="Most steps spent on one goal."),
    replan_every: int = typer.Option(3, min=1, help="Planner recomputes its path every this many steps."),
    width: int = typer.Option(128, help="Simulated image width (px)."),
    height: int = typer.Option(96, help="Simulated image height (px)."),
    stochastic: bool = typer.Option(False, help="Sample goals from learned policies instead of taking the mean."),
    seed: int = typer.Option(0, help="Base seed of start poses and noise (the same for every policy)."),
    scene_cache: Optional[Path] = typer.Option(None, help="Folder keeping generated scenes."),
    config: Optional[Path] = typer.Option(None, help="TOML/JSON with [explore] settings."),
) -> None:
    """Compare goal policies: mean disagreement collected and explored area per episode."""
    from lookaround_cli.policy.config import SensorConfig
    from lookaround_cli.policy.goals import make_goal_source
    from lookaround_cli.policy.runner import evaluate, markdown_table, write_evaluation
    from lookaround_cli.policy.scenes import parse_scenes

    _prepare_report(out, "explore-eval", [*scenes, *policy, detector, config, scene_cache])
    refs = parse_scenes(scenes)
    ex = _explorer_config(goal_interval, steps, "disagreement", detector, True, replan_every, config)
    sensor = SensorConfig(width=width, height=height, seed=seed)
    factories: dict[str, Callable[[], GoalSource]] = {}
    for p in policy:
        src = make_goal_source(p, 0.18, 30.0, ex.occupancy.cell_m, not stochastic)
        factories[p] = _returning(src)
    with progress_bar("eval", unit="episodes") as update:
        res = evaluate(factories, refs, episodes, ex, sensor, str(scene_cache) if scene_cache else None, seed, update)
    doc = write_evaluation(res, out, {"command": _command(), "scenes": [r.key for r in refs], "episodes_per_scene": episodes,
                                      "detector": detector, "steps": steps, "sensor": [width, height]})
    console.print(markdown_table(doc["summary"]))


@explore_app.command("replay")
def replay_cmd(
    dataset: Path = typer.Argument(..., help="Dataset folder (from ingest or `sim record --format dataset`)."),
    policy: str = typer.Option("lookaround", help=_POLICY_HELP),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder for the trace, goals and pictures."),
    detections: Optional[str] = typer.Option(None, help="Name of the dataset's detections (default: its only one)."),
    goal_interval: int = typer.Option(20, min=1, help="Frames between decision points."),
    floor_z: Optional[float] = typer.Option(None, help="Floor height in the world frame (m); default: estimated from depth."),
    stochastic: bool = typer.Option(False, help="Sample goals from a learned policy instead of taking the mean."),
    config: Optional[Path] = typer.Option(None, help="TOML/JSON with [explore] settings."),
) -> None:
    """Feed a recorded dataset through the maps and a policy: disagreement trace, goals it would choose, pictures."""
    from lookaround_cli.policy.goals import make_goal_source
    from lookaround_cli.policy.replay import replay

    ds_parts = [dataset / n for n in ("dataset.json", "frames.jsonl", "rgb", "depth", "annotations", "detections", "labels")]
    _prepare_report(out, "replay", [dataset, *ds_parts, policy, config], inside_ok=[dataset])
    ex = _explorer_config(goal_interval, 300, "disagreement", "gt-noisy", False, 1, config)
    src = make_goal_source(policy, 0.18, 30.0, ex.occupancy.cell_m, not stochastic)
    with progress_bar("replay", unit="frames") as update:
        s = replay(dataset, src, out, ex, detections, floor_z, progress=update)
    _table(f"explore replay → {out}", {"policy": s["policy"], "detections": s["detections"], "frames": s["frames"],
                                        **{f"{ep} disagreement": round(v["disagreement"], 1) for ep, v in s["episodes"].items()}})

