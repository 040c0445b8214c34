"""`lookaround explore run/replay/eval` end to end: an online run writes a log that `ingest` reads."""

from __future__ import annotations

import csv
import json

import pytest
import torch

from lookaround_cli.cli.app import main
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.policy.checkpoint import build_policy, export_policy
from lookaround_cli.policy.config import ObservationConfig
from lookaround_cli.errors import InputError
from lookaround_cli.policy.scenes import parse_scenes

torch.set_num_threads(1)
SMALL_IMG = ["--width", "64", "--height", "48"]


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    (ref,) = parse_scenes(["plain:1@2"])
    return ref.load().save(tmp_path_factory.mktemp("explore") / "scene")


@pytest.fixture(scope="module")
def untrained_policy(tmp_path_factory):
    torch.manual_seed(0)
    obs = ObservationConfig(size=64, cell_m=0.3)
    path = tmp_path_factory.mktemp("pol") / "policy.pt"
    return export_policy(build_policy(obs, {"log_std_init": -1.0}), obs, path, {"log_std_init": -1.0}, {"goal_interval": 6})


def test_explore_run_writes_a_log_that_ingests(scene_dir, tmp_path):
    log, ds_dir = tmp_path / "log", tmp_path / "ds"
    assert main(["explore", "run", "--scene", str(scene_dir), "--policy", "frontier", "--steps", "12", "--goal-interval", "6",
                 "--out", str(log), *SMALL_IMG]) == 0
    assert (log / "metadata.yaml").is_file() and (log / "ground_truth.json").is_file() and (log / "trajectory.png").is_file()
    for name in ("topdown.png", "trace.csv", "trace.png", "decisions.json", "summary.json"):
        assert (log / "explore" / name).is_file(), name
    rows = list(csv.DictReader((log / "explore" / "trace.csv").open()))
    assert len(rows) == 13 and int(rows[-1]["step"]) == 12
    summary = json.loads((log / "explore" / "summary.json").read_text())
    assert summary["frames"] == 13 and summary["policy"] == "frontier"
    assert main(["ingest", str(log), "--out", str(ds_dir)]) == 0
    ds = Dataset(ds_dir)
    assert len(ds) == 13 and ds.annotation_path().is_file()
    assert main(["explore", "run", "--scene", str(scene_dir), "--policy", "frontier", "--steps", "3", "--out", str(log), *SMALL_IMG]) == 2


def test_explore_run_with_a_learned_policy_then_replay(scene_dir, untrained_policy, tmp_path):
    from lookaround_cli.detection.cache import run_detection
    from lookaround_cli.detection.class_map import ClassMap
    from lookaround_cli.detection.config import InferenceConfig, compact_config
    from lookaround_cli.detection.inference import Detector, DetectorInfo
    from lookaround_cli.detection.models import build_detector

    ds_dir = tmp_path / "ds"
    assert main(["explore", "run", "--scene", str(scene_dir), "--policy", str(untrained_policy), "--steps", "12",
                 "--goal-interval", "6", "--format", "dataset", "--out", str(ds_dir), *SMALL_IMG]) == 0
    ds = Dataset(ds_dir)
    assert len(ds) == 13 and (ds_dir / "explore" / "topdown.png").is_file()
    dec = json.loads((ds_dir / "explore" / "decisions.json").read_text())
    assert 2 <= len(dec) <= 12 and sum(d["steps"] for d in dec) == 12
    cfg = compact_config(min_size=48, max_size=64, box_detections_per_img=10)
    torch.manual_seed(0)
    det = Detector(build_detector(cfg).eval(), DetectorInfo(cfg, ClassMap.from_names(cfg.class_names, cfg.class_names), "0" * 64, "test"),
                   InferenceConfig(batch_size=2, chunk_size=8, precision="fp32", score_thresh=0.01, device="cpu"))
    run_detection(ds, "rand", det)
    for pol in ("frontier", str(untrained_policy)):
        out = tmp_path / f"replay-{pol[-4:]}"
        assert main(["explore", "replay", str(ds_dir), "--policy", pol, "--goal-interval", "5", "--out", str(out)]) == 0
        goals = json.loads((out / "goals.json").read_text())
        assert len(goals) == 3 and all(g["goal"] is None or len(g["goal"]) == 2 for g in goals)
        rows = list(csv.DictReader((out / "trace.csv").open()))
        assert len(rows) == 13 and all(float(r["explored_m2"]) >= 0 for r in rows)
        summary = json.loads((out / "summary.json").read_text())
        ep = next(iter(summary["episodes"].values()))
        assert ep["frames"] == 13 and abs(ep["floor_z"]) < 0.2  # estimated from the depth: the floor is at z = 0
        assert any(p.name.endswith("_topdown.png") for p in out.iterdir())
    assert any((tmp_path / f"replay-{str(untrained_policy)[-4:]}" / "observations").iterdir())


def test_explore_eval_writes_a_table(scene_dir, tmp_path):
    out = tmp_path / "eval"
    assert main(["explore", "eval", "--scenes", str(scene_dir), "--policy", "random-goals", "--policy", "frontier",
                 "--episodes", "1", "--steps", "10", "--out", str(out), *SMALL_IMG]) == 0
    doc = json.loads((out / "evaluation.json").read_text())
    assert set(doc["summary"]) == {"random-goals", "frontier"} and len(doc["episodes"]) == 2
    assert "| frontier |" in (out / "evaluation.md").read_text()


def test_explore_errors_are_one_line(scene_dir, tmp_path, capsys):
    assert main(["explore", "run", "--scene", str(scene_dir), "--policy", str(tmp_path / "nope.pt"), "--out", str(tmp_path / "x")]) == 2
    assert main(["explore", "train", "--scenes", "no-such-scene", "--out", str(tmp_path / "y")]) == 2
    assert main(["explore", "replay", str(tmp_path), "--policy", "frontier", "--out", str(tmp_path / "z")]) == 2
    err = capsys.readouterr().err
    assert "no policy file" in err and "not a scene folder" in err and "not a lookaround dataset" in err


def _episode_goals(scene, src, seed: int) -> list:
    from lookaround_cli.policy.config import ExplorerConfig, SensorConfig
    from lookaround_cli.policy.env import make_sim_explorer
    from lookaround_cli.policy.runner import run_episode
    import numpy as np

    cfg = ExplorerConfig(goal_interval=6, episode_steps=18)
    ex = make_sim_explorer(scene, "t", cfg, SensorConfig(width=64, height=48, seed=seed), None)
    dec = run_episode(ex, src, np.random.default_rng([seed, 2]), cfg.reward, None, seed)
    return [d.goal for d in dec]


def test_goal_sources_start_each_episode_fresh_and_sampling_is_seeded(scene_dir, untrained_policy):
    """A frontier picker reused across episodes behaves as a fresh one; sampled policy goals follow the seed."""
    from lookaround_cli.policy.goals import make_goal_source
    from lookaround_cli.sim.scene import Scene

    scene = Scene.load(scene_dir)
    reused = make_goal_source("frontier")
    _episode_goals(scene, reused, 1)
    assert _episode_goals(scene, reused, 2) == _episode_goals(scene, make_goal_source("frontier"), 2)
    a = _episode_goals(scene, make_goal_source(str(untrained_policy), deterministic=False), 3)
    torch.manual_seed(123)  # the global generator must not matter
    b = _episode_goals(scene, make_goal_source(str(untrained_policy), deterministic=False), 3)
    assert a == b and len(a) >= 2
    c = _episode_goals(scene, make_goal_source(str(untrained_policy), deterministic=False), 4)
    assert c != a


def test_scene_specs_take_every_registered_style_including_hyphenated_ones():
    refs = parse_scenes(["viewdep-target:3-4", "shifted:7@2"])
    assert [(r.key, r.style, r.seed, r.rooms) for r in refs] == [
        ("viewdep-target:3", "viewdep-target", 3, None), ("viewdep-target:4", "viewdep-target", 4, None),
        ("shifted:7@2", "shifted", 7, 2)]
    with pytest.raises(InputError, match="unknown|style"):
        parse_scenes(["no-such-style:1"])
