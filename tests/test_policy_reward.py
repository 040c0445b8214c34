"""The view-change reward (issue 20) on constructed maps with known values, and the online map's
score threshold aligned with the labeller's."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from lookaround_cli.labeling.config import LabelConfig
from lookaround_cli.policy.config import ExplorerConfig, RewardConfig, SensorConfig
from lookaround_cli.policy.rewards import RewardTracker, ViewChangeReward


def H(p):
    p = np.asarray(p, float)
    p = p[p > 0]
    return float(-(p * np.log(p)).sum())


@dataclass
class _Inst:
    centroid: np.ndarray

    def __len__(self) -> int:
        return len(self.centroid)


@dataclass
class FakeMap:
    """What the reward reads of an ExplorationMap: instances' centroids, their entropies, the path."""

    centroids: list = field(default_factory=list)
    entropies: list = field(default_factory=list)
    trajectory: list = field(default_factory=list)

    def instances(self):
        return _Inst(np.array([[x, y, 0.5] for x, y in self.centroids]).reshape(-1, 3))

    def instance_scores(self):
        return np.array(self.entropies, float)


def test_view_change_pays_entropy_gained_from_a_new_bearing_only():
    cfg = RewardConfig(kind="view-change")
    m = FakeMap([(0.0, 0.0), (5.0, 5.0)], [H([0.1, 0.9]), H([0.2, 0.8])], [(2.0, 0.0, math.pi)])  # east of instance 0
    r = ViewChangeReward(cfg)
    r.reset(m)
    # 1) the same bearing again, entropy up: no new sector, no reward
    m.trajectory.append((2.1, 0.05, math.pi))
    m.entropies[0] = H([0.3, 0.7])
    assert r(m) == 0.0
    # 2) seen from the north (a new sector) and the views now conflict: reward = the entropy gained
    m.trajectory.append((0.0, 2.0, -math.pi / 2))
    m.entropies[0] = H([0.5, 0.5])
    assert r(m) == pytest.approx(H([0.5, 0.5]) - H([0.3, 0.7]))
    assert r.last_detail[0]["new_sectors"] == [2]
    # 3) from the west, the new view agrees (entropy falls): 0, or the signed change with view_signed
    signed = ViewChangeReward(replace(cfg, view_signed=True))
    signed.reset(m)
    m.trajectory.append((-2.0, 0.0, 0.0))
    m.entropies[0] = H([0.2, 0.8])
    assert r(m) == 0.0
    assert signed(m) == pytest.approx(H([0.2, 0.8]) - H([0.5, 0.5]))


def test_view_change_ignores_first_sightings_and_matches_moved_instances():
    cfg = RewardConfig(kind="view-change")
    m = FakeMap([], [], [(0.0, 0.0, 0.0)])
    r = ViewChangeReward(cfg)
    r.reset(m)
    # a new instance with one very uncertain detection: the paper's reward pays for it, this does not
    m.centroids, m.entropies = [(2.0, 0.0)], [H([0.34, 0.33, 0.33])]
    m.trajectory.append((0.1, 0.0, 0.0))
    assert r(m) == 0.0
    # the instance grows (centroid moves 0.2 m, id changes order) and is seen from a new side
    m.centroids, m.entropies = [(9.0, 9.0), (2.2, 0.0)], [0.5, H([0.25] * 4)]
    m.trajectory.append((2.2, 2.0, -math.pi / 2))
    assert r(m) == pytest.approx(H([0.25] * 4) - H([0.34, 0.33, 0.33]))
    assert len(r.last_detail) == 1  # the far new instance (9, 9) is neither matched nor in view
    # scaled through the tracker; the tracker's potential is what it collected
    t = RewardTracker(replace(cfg, scale=2.0))
    m2 = FakeMap([(0.0, 0.0)], [0.1], [(2.0, 0.0, math.pi)])
    t.reset(m2)
    m2.trajectory.append((0.0, -2.0, math.pi / 2))
    m2.entropies = [0.6]
    assert t.reward(m2) == pytest.approx(2.0 * 0.5)
    assert t.potential(m2) == pytest.approx(0.5)


def test_paper_reward_stays_the_default_and_selectable():
    assert RewardConfig().kind == "disagreement"
    from lookaround_cli.errors import InputError

    with pytest.raises(InputError):
        RewardConfig(kind="nope")


def test_online_map_threshold_is_the_labellers_and_drops_weak_detections():
    from lookaround_cli.core.detections import FrameDetections
    from lookaround_cli.policy.env import make_sim_explorer
    from lookaround_cli.policy.scenes import parse_scenes

    assert ExplorerConfig().map_score_threshold == LabelConfig().map_score_threshold == 0.5
    (ref,) = parse_scenes(["plain:1@2"])
    scene = ref.load(None)

    class Fixed:
        """Every visible pixel of task objects as one detection of score ``s``."""

        name = "fixed"

        def __init__(self, s):
            self.s = s

        def detect(self, frame, view_id):
            inst = np.asarray(frame.ground_truth.instance)
            mask = (inst > 0)[None]
            probs = np.array([[1 - self.s, self.s] + [0.0] * (len(scene.classes) - 1)], np.float32)
            if not mask.any():
                return FrameDetections.empty(*inst.shape, len(scene.classes))
            return FrameDetections(mask, probs, np.array([self.s], np.float32), np.array([1]))

    counts = {}
    for s in (0.3, 0.7):
        ex = make_sim_explorer(scene, ref.key, ExplorerConfig(episode_steps=12), SensorConfig(width=64, height=48), None,
                               detector=Fixed(s))
        ex.detector = Fixed(s)  # make_sim_explorer builds its own for gt-noisy configs
        ex.reset(seed=0)
        from lookaround_cli.core.robot import Action

        for _ in range(11):  # look around in place: every view goes through the explorer's detection path
            ex._ingest(ex.backend.step(Action.TURN_LEFT))
        counts[s] = len(ex.map.voxels)
    assert counts[0.3] == 0 and counts[0.7] > 0
