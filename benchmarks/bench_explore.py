"""Benchmark: Look Around environment steps/s, with and without the per-view detection cache.

Workload: the macro-action environment (``ExploreEnv``) in one source-style apartment
(``source:3``), random goals (uniform actions in the observation window, fixed seed), several
300-step episodes with random start poses; the same seeds for every variant. One thread.
Variants:

- ``gt-noisy``: the stand-in detector (ground-truth masks + view-dependent class noise); depth-only
  rendering at 128x96 (the training setting);
- ``compact``: the compact MobileNetV3 Mask R-CNN on 128x96 colour frames (upscaled to its
  320x240 input). Its weights are ``data_samples/detector/compact_source.pt`` when present,
  otherwise random (same architecture and cost: timing only).

Each variant runs with the cache off and on (``cache_xy_m`` 0.1 m, ``cache_yaw_deg`` 10); the
report gives steps/s, the cache hit rate, the detector runs and where the time goes. Two
workloads: ``random`` (random start poses and goals: few exact revisits, the cache's worst case)
and ``repeat`` (every episode starts at the same pose with the same goal sequence, as when several
runs explore the same place: from the second episode on, every view is a revisit).

Two more measurements (issue 20), with the stand-in detector and the cache on, the training
setting: ``train``: PPO training (``lookaround_cli.policy.training.train``, the default network and
PPO settings, ``--train-steps`` environment steps, updates included); ``eval``: whole evaluation
episodes (``runner.run_episode``) per goal policy (random goals, frontier, greedy-disagreement,
untrained, the bundled Look Around), so the pickers' own cost shows.

``--channels-last`` adds compact rows with the detector in channels_last memory format (opt-in:
faster convolutions, other float rounding, so other outcome digests).

Run: ``.venv/bin/python -m benchmarks.bench_explore [--episodes 3] [--compact-episodes 2] [--modes env,train,eval] [--channels-last]``
Writes ``benchmarks/results/explore.json`` and ``benchmarks/results/explore.md``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import sys
import time
from dataclasses import replace

import numpy as np
import torch

from benchmarks.common import ROOT

from lookaround_cli.policy.config import DetectorConfig, ExplorerConfig, SensorConfig
from lookaround_cli.policy.detectors import CheckpointDetections
from lookaround_cli.policy.env import ExploreEnv
from lookaround_cli.policy.explorer import DETECT_BATCH
from lookaround_cli.policy.scenes import parse_scenes

CHECKPOINT = ROOT / "data_samples" / "detector" / "compact_source.pt"


def _compact_detector(min_score: float = 0.0, channels_last: bool = False):
    from lookaround_cli.detection.class_map import ClassMap
    from lookaround_cli.detection.config import InferenceConfig, compact_config
    from lookaround_cli.detection.inference import Detector, DetectorInfo
    from lookaround_cli.detection.models import build_detector

    if CHECKPOINT.is_file():
        det = Detector.from_weights(CHECKPOINT, config=InferenceConfig(batch_size=1, threads=1, device="cpu",
                                                                       channels_last=channels_last))
        return CheckpointDetections.from_detector(det, "compact_source", min_score), "compact_source.pt"
    cfg = compact_config()
    torch.manual_seed(0)
    det = Detector(build_detector(cfg).eval(), DetectorInfo(cfg, ClassMap.from_names(cfg.class_names, cfg.class_names), "0" * 64, "random"),
                   InferenceConfig(batch_size=1, threads=1, precision="fp32", score_thresh=0.05, device="cpu",
                                   channels_last=channels_last))
    return CheckpointDetections.from_detector(det, "compact-random", min_score), "random weights (timing only)"


def run_variant(scene: str, detector: str, cache: bool, episodes: int, seed: int, workload: str = "random",
                floor: bool = False, batch: int = 1, channels_last: bool = False) -> dict:
    """One row: ``floor`` lets the checkpoint detector skip the detections the map drops
    (:func:`~lookaround_cli.policy.detectors.raise_score_floor`, the library's default since issue 24;
    without it, the detector as before: masks of every detection scoring >= 0.05); ``batch``: views per
    detector pass (``Explorer.detect_batch``; 1 = each view when seen, as at the session's start);
    ``channels_last``: the detector in channels_last memory format (``InferenceConfig.channels_last``,
    opt-in: faster convolutions, other float rounding, so not the same exploration)."""
    cfg = ExplorerConfig(detector=DetectorConfig(spec="gt-noisy" if detector == "gt-noisy" else "checkpoint", cache=cache))
    sensor = SensorConfig(seed=seed, color=detector != "gt-noisy")
    env = ExploreEnv(parse_scenes([scene]), cfg, sensor, scene_cache_dir=str(ROOT / "benchmarks" / "_work" / "explore" / "scenes"))
    weights = "stand-in"
    if detector != "gt-noisy":
        src, weights = _compact_detector(cfg.map_score_threshold if floor else 0.0, channels_last)
        env._shared_detector = src  # reuse one loaded detector for the scene
        env.config = replace(env.config, detector=replace(env.config.detector, spec=str(CHECKPOINT)))
    rng = np.random.default_rng(seed)
    frames, macro = 0, 0
    outcome = hashlib.sha256()  # every observation and reward: equal digests = the same exploration
    t0, c0 = time.perf_counter(), time.process_time()
    for e in range(episodes):
        if workload == "repeat":
            env.reset(seed=seed)
            rng = np.random.default_rng(seed)
        else:
            env.reset(seed=seed if e == 0 else None)
        env.explorer.detect_batch = batch
        done = False
        while not done:
            obs, rew, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            for v in (obs.values() if isinstance(obs, dict) else [obs]):
                outcome.update(np.ascontiguousarray(v).tobytes())
            outcome.update(np.float64(rew).tobytes())
            frames += info["frames"]
            macro += 1
            done = term or trunc
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    t = env.explorer.timing.to_dict()
    cs = env.cache_stats()
    return {"workload": workload, "detector": detector, "weights": weights, "cache": cache, "score_floor": floor,
            "detect_batch": batch, "channels_last": channels_last,
            "outcome_sha256": outcome.hexdigest()[:16], "episodes": episodes, "steps": frames, "goals": macro,
            "wall_s": round(wall, 2), "steps_per_s": round(frames / wall, 2), "goals_per_s": round(macro / wall, 3),
            "cpu_s": round(cpu, 2), "steps_per_cpu_s": round(frames / cpu, 2), "load_average_1min": round(os.getloadavg()[0], 1),
            "detector_runs": int(t["detector_runs"]), "cache_hit_rate": round(cs["hit_rate"], 3),
            "time_split_s": {k: round(v, 2) for k, v in t.items() if k.endswith("_s")}}


def run_train(scene: str, steps: int, seed: int) -> dict:
    """PPO training throughput: environment steps/s including the PPO updates (a throwaway run folder)."""
    import tempfile

    from lookaround_cli.policy.config import PPOTrainConfig
    from lookaround_cli.policy.training import train

    with tempfile.TemporaryDirectory() as tmp:
        cfg = PPOTrainConfig(steps=steps, seed=seed, checkpoint_every=10**9, sensor=SensorConfig(seed=seed))
        t0 = time.perf_counter()
        r = train(parse_scenes([scene]), f"{tmp}/run", cfg, scene_cache_dir=str(ROOT / "benchmarks" / "_work" / "explore" / "scenes"))
        wall = time.perf_counter() - t0
    return {"mode": "train", "policy": "PPO (GoalMapPolicy)", "steps": r.steps, "episodes": r.episodes, "wall_s": round(wall, 2),
            "steps_per_s": round(r.steps / wall, 2)}


def run_eval(scene: str, policy: str, episodes: int, seed: int) -> dict:
    """Evaluation throughput of one goal policy: whole episodes, the picker's decisions included."""
    from lookaround_cli.policy.config import RewardConfig
    from lookaround_cli.policy.env import make_sim_explorer
    from lookaround_cli.policy.goals import make_goal_source
    from lookaround_cli.policy.detectors import ViewCache
    from lookaround_cli.policy.runner import run_episode

    (ref,) = parse_scenes([scene])
    cfg = ExplorerConfig()
    ex = make_sim_explorer(ref.load(ROOT / "benchmarks" / "_work" / "explore" / "scenes"), ref.key, cfg,
                           SensorConfig(seed=seed), ViewCache(cfg.detector.cache_max_views))
    src = make_goal_source(policy, deterministic=False)
    steps, goals = 0, 0
    t0 = time.perf_counter()
    for e in range(episodes):
        d = run_episode(ex, src, np.random.default_rng(seed + e), RewardConfig(), seed=seed + e)
        steps += ex.steps
        goals += len(d)
    wall = time.perf_counter() - t0
    return {"mode": "eval", "policy": policy, "steps": steps, "episodes": episodes, "goals": goals, "wall_s": round(wall, 2),
            "steps_per_s": round(steps / wall, 2)}


def _batch_cell(r: dict) -> str:
    """The batch column: views per detector pass, ``cl`` for the opt-in channels_last detector."""
    return f"{r.get('detect_batch', 1)}{' cl' if r.get('channels_last') else ''}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="source:3")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--compact-episodes", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-compact", action="store_true")
    ap.add_argument("--workloads", default="random,repeat", help="comma-separated: random, repeat")
    ap.add_argument("--modes", default="env,train,eval", help="comma-separated: env (the variants above), train, eval")
    ap.add_argument("--channels-last", action="store_true",
                    help="add compact rows with the detector in channels_last format (opt-in: different float rounding)")
    ap.add_argument("--train-steps", type=int, default=1500, help="environment steps of the training measurement")
    ap.add_argument("--eval-episodes", type=int, default=2, help="episodes per policy of the evaluation measurement")
    args = ap.parse_args()
    torch.set_num_threads(1)
    modes = args.modes.split(",")
    rows = []
    policy_rows = []
    if "train" in modes:
        policy_rows.append(run_train(args.scene, args.train_steps, args.seed))
        print(json.dumps(policy_rows[-1]), flush=True)
    if "eval" in modes:
        for pol in ("random-goals", "frontier", "greedy-disagreement", "untrained", "lookaround"):
            policy_rows.append(run_eval(args.scene, pol, args.eval_episodes, args.seed))
            print(json.dumps(policy_rows[-1]), flush=True)
    for workload in (args.workloads.split(",") if "env" in modes else []):
        for det, n in (("gt-noisy", args.episodes), ("compact", args.compact_episodes)):
            if det == "compact" and args.skip_compact:
                continue
            for cache in (False, True):
                settings = [(False, 1, False), (True, 1, False), (True, DETECT_BATCH, False)] if det == "compact" else [(False, 1, False)]
                if det == "compact" and args.channels_last:
                    settings.append((True, DETECT_BATCH, True))
                for floor, batch, cl in settings:
                    r = run_variant(args.scene, det, cache, n, args.seed, workload, floor, batch, cl)
                    print(json.dumps(r), flush=True)
                    rows.append(r)
    prev = ROOT / "benchmarks" / "results" / "explore.json"
    if "env" not in modes and prev.is_file():  # keep the variants measured before, and their command
        old = json.loads(prev.read_text())
        rows = old.get("results", [])
        env_command = old.get("env_command", old.get("command"))
    else:
        env_command = "python -m benchmarks.bench_explore " + " ".join(sys.argv[1:])
    if not policy_rows and prev.is_file():  # likewise the training and evaluation rows
        policy_rows = json.loads(prev.read_text()).get("training_and_evaluation", [])
    out = {"benchmark": "explore env steps/s", "scene": args.scene, "sensor": "128x96", "replan_every": 3,
           "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(), "torch_threads": 1,
                       "note": "2 cores shared with other jobs: absolute numbers are noisy, ratios less so"},
           "command": "python -m benchmarks.bench_explore " + " ".join(sys.argv[1:]), "env_command": env_command, "results": rows,
           "training_and_evaluation": policy_rows}
    res = ROOT / "benchmarks" / "results"
    res.mkdir(parents=True, exist_ok=True)
    (res / "explore.json").write_text(json.dumps(out, indent=2) + "\n")
    lines = ["# Look Around environment throughput", "", f"Scene `{args.scene}`, 128x96 frames, random goals, 300-step episodes, "
             "one thread, same seeds for every row. `python -m benchmarks.bench_explore`.", "",
             "Score floor: the compact detector skips the masks of detections the online map drops "
             "(`raise_score_floor`, the library's default since issue 24); off = the detector as before. "
             "Batch: views per detector pass within a macro-step (`Explorer.detect_batch`, default "
             f"{DETECT_BATCH}); 1 = each view when it is seen. Floor off and batch 1 is the session's starting commit. "
             "Batch `8 cl` (`--channels-last`, opt-in): the detector in channels_last memory format "
             "(`InferenceConfig.channels_last`): faster convolutions with other float rounding, so another exploration "
             "(its outcome differs).", "",
             "| workload | detector | cache | score floor | batch | episodes | steps/s | goals/s | detector runs / frames | cache hit rate | "
             "sensor s | detector s | maps s (incl. detector) | plan s | outcome |",
             "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        ts = r["time_split_s"]
        compact = r["detector"] != "gt-noisy"
        floor = "on" if r.get("score_floor") else "off"
        lines.append(f"| {r['workload']} | {r['detector']} ({r['weights']}) | {'on' if r['cache'] else 'off'} | {floor if compact else '-'} | "
                     f"{_batch_cell(r) if compact else '-'} | {r['episodes']} | "
                     f"{r['steps_per_s']:.1f} | {r['goals_per_s']:.2f} | {r['detector_runs']} / {r['steps'] + r['episodes']} | "
                     f"{r['cache_hit_rate']:.2f} | {ts['sensor_s']:.1f} | {ts['detect_s']:.1f} | {ts['maps_s']:.1f} | {ts['plan_s']:.1f} | "
                     f"`{r.get('outcome_sha256', '')}` |")
    loads = [r["load_average_1min"] for r in rows if "load_average_1min" in r]
    if loads:
        lines += ["", f"1-min load average at the end of each row: {min(loads):.1f}-{max(loads):.1f} (2 shared cores: "
                  "wall-clock rates follow the load; steps per CPU-second are in explore.json and in the ratios below)."]
    compact_rows = [r for r in rows if r["detector"] == "compact"]
    pairs = [(a, b) for a in compact_rows for b in compact_rows if not a.get("score_floor") and a.get("detect_batch", 1) == 1
             and b is not a and (a["workload"], a["cache"]) == (b["workload"], b["cache"])]
    if pairs:
        lines += ["", "Compact detector against the starting commit's setting (floor off, batch 1; same run, same seeds; "
                  "target >= 2x steps per CPU-second, issue 24):", "",
                  "| workload | cache | score floor | batch | steps/s ratio | steps per CPU-s: start, this | ratio per CPU-s | "
                  "CPU ms per step: start, this | detector s ratio | same outcome |",
                  "|---|---|---|---:|---:|---:|---:|---:|---:|---|"]
        lines += [f"| {a['workload']} | {'on' if a['cache'] else 'off'} | {'on' if b.get('score_floor') else 'off'} | "
                  f"{_batch_cell(b)} | {b['steps_per_s'] / a['steps_per_s']:.2f} | "
                  f"{a['steps_per_cpu_s']:.1f}, {b['steps_per_cpu_s']:.1f} | **{b['steps_per_cpu_s'] / a['steps_per_cpu_s']:.2f}** | "
                  f"{1000 / a['steps_per_cpu_s']:.1f}, {1000 / b['steps_per_cpu_s']:.1f} | "
                  f"{a['time_split_s']['detect_s'] / max(b['time_split_s']['detect_s'], 1e-9):.2f} | "
                  f"{'yes' if a.get('outcome_sha256') == b.get('outcome_sha256') else 'NO'} |" for a, b in pairs]
        lines += ["", "How far from the target: 2x means half the starting commit's CPU ms per step (the column above); "
                  "what remains of a step besides the detector (rendering, mapping, planning) and the options left are in "
                  "`docs/benchmarks.md`, \"Exploration with the real detector\"."]
    if policy_rows:
        lines += ["", "## Training and evaluation (stand-in detector, cache on, 128x96)", "",
                  "| mode | policy | episodes | steps | steps/s |", "|---|---|---:|---:|---:|"]
        lines += [f"| {r['mode']} | {r['policy']} | {r['episodes']} | {r['steps']} | {r['steps_per_s']:.1f} |" for r in policy_rows]
    (res / "explore.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
