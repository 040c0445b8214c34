"""Mean-goal spread of goal policies (issue 20): is the deterministic goal on the robot or out in the map?

Protocol: observations are collected along frontier-exploration episodes (stand-in detector,
128x96, 300 steps, decision every 20 steps) in held-out ``shifted`` scenes that no policy was
trained on (default ``shifted:100-101``, seeds 0); every policy is asked for its *mean* goal
(deterministic) on the same observations. Reported per policy: the median and quartiles of the
mean goal's distance from the robot (m), and the standard deviation of the mean goal's offset
over the observations (m; near 0: the same offset whatever the maps show).

``raw-untrained:SEED`` is the random network with the goal map of the policies before the fix
(raw logits), the cause of the collapse.

Run: ``.venv/bin/python -m benchmarks.goal_spread [--policy NAME_OR_PATH ...] [--scenes shifted:100-101]``
Writes ``benchmarks/results/goal_spread.json`` and ``.md`` (``--name NAME``: ``NAME.json`` and ``.md``).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import torch

from benchmarks.common import ROOT

from lookaround_cli.policy.config import ExplorerConfig, ObservationConfig, SensorConfig
from lookaround_cli.policy.env import make_sim_explorer
from lookaround_cli.policy.goals import LearnedGoals, make_goal_source
from lookaround_cli.policy.observation import ObservationBuilder
from lookaround_cli.policy.scenes import parse_scenes


def collect(scenes: str, seed: int) -> list[np.ndarray]:
    """Observations (default window) at the decision points of frontier episodes."""
    cfg = ExplorerConfig()
    builder = ObservationBuilder(ObservationConfig(), cfg.occupancy.cell_m)
    out = []
    for ref in parse_scenes([scenes]):
        ex = make_sim_explorer(ref.load(ROOT / "benchmarks" / "_work" / "explore" / "scenes"), ref.key, cfg,
                               SensorConfig(seed=seed), None)
        src = make_goal_source("frontier")
        ex.reset(seed=seed)
        src.reset()
        rng = np.random.default_rng(seed)
        while not ex.done:
            out.append(builder.build(ex.map, ex.pose))
            ex.drive(src.choose(ex.map, ex.pose, rng))
    return out


def _source(policy: str):
    """A goal source; ``raw-untrained:SEED`` is the random network with the goal map before the fix."""
    if policy.startswith("raw-untrained:"):
        from lookaround_cli.policy.checkpoint import LoadedPolicy, build_policy

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(policy.split(":")[1]))
            pol = build_policy(ObservationConfig(), {"log_std_init": -1.0})
        return LearnedGoals(LoadedPolicy(pol, ObservationConfig(), {}, policy), 0.05)
    return make_goal_source(policy, deterministic=True)


def spread(policy: str, obs: list[np.ndarray]) -> dict:
    src = _source(policy)
    assert isinstance(src, LearnedGoals), f"{policy} is not a learned policy"
    half = src.policy.observation.half_extent_m * src.policy.observation.goal_range
    off = np.array([src.policy.act(o, True) for o in obs], np.float64) * half
    d = np.linalg.norm(off, axis=1)
    q1, med, q3 = np.percentile(d, [25, 50, 75])
    return {"policy": policy, "observations": len(obs), "median_m": round(float(med), 2), "q1_m": round(float(q1), 2),
            "q3_m": round(float(q3), 2), "offset_std_m": [round(float(v), 2) for v in off.std(axis=0)],
            "heat_norm": bool(getattr(src.policy.policy.features_extractor, "heat_norm", False))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", action="append", default=None, help="learned policies (default: lookaround, untrained:0-2, raw-untrained:0-2)")
    ap.add_argument("--scenes", action="append", default=None, help="scene sets, repeatable (default: shifted:100-101)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--name", default="goal_spread", help="result file stem under benchmarks/results/ (default goal_spread)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    pols = args.policy or ["lookaround", *[f"{k}:{s}" for k in ("untrained", "raw-untrained") for s in range(3)]]
    rows = []
    for sc in args.scenes or ["shifted:100-101"]:
        obs = collect(sc, args.seed)
        rows += [{"scenes": sc, **spread(p, obs)} for p in pols]
    for r in rows:
        print(json.dumps(r), flush=True)
    res = ROOT / "benchmarks" / "results"
    res.mkdir(parents=True, exist_ok=True)
    doc = {"benchmark": "mean-goal spread", "seed": args.seed,
           "command": "python -m benchmarks.goal_spread " + " ".join(sys.argv[1:]), "results": rows}
    (res / f"{args.name}.json").write_text(json.dumps(doc, indent=2) + "\n")
    lines = ["# Mean-goal spread", "", f"Observations at the decision points of frontier episodes (seed {args.seed}); each "
             f"policy's deterministic (mean) goal. `{doc['command']}`", "",
             "| scenes | policy | goal map | observations | median distance to robot (m) | quartiles (m) | offset std x, y (m) |",
             "|---|---|---|---:|---:|---:|---:|"]
    lines += [f"| {r['scenes']} | {r['policy']} | {'standardised' if r['heat_norm'] else 'raw logits'} | {r['observations']} | {r['median_m']} | "
              f"{r['q1_m']}-{r['q3_m']} | {r['offset_std_m'][0]}, {r['offset_std_m'][1]} |" for r in rows]
    (res / f"{args.name}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
