"""The macro-action gymnasium environment: one ``step`` = one long-term goal.

``ExploreEnv`` wraps an :class:`~.explorer.Explorer` over simulator scenes. An action
``a in [-1, 1]^2`` is a goal in the observation window (see :mod:`.observation`); the planner
drives the robot there for up to ``goal_interval`` (20) steps; the reward is the increase of the
configured potential over those steps (:mod:`.rewards`), so the rewards of a macro-step are the
sum of its per-step increases; the episode is truncated after ``episode_steps`` (300) actions.
``info`` carries ``frames`` (actions this macro-step), ``status``, ``goal`` and, at the end of an
episode, ``episode_metrics`` (final disagreement, explored area...).

Each reset picks one of the scenes at random (seeded) and a random free start pose.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from lookaround_cli.core.robot import AgentState
from lookaround_cli.policy.checkpoint import ACTION_SPACE, observation_space
from lookaround_cli.policy.config import ExplorerConfig, SensorConfig
from lookaround_cli.policy.detectors import GT_NOISY, OnlineDetector, ViewCache, make_online_detector
from lookaround_cli.policy.explorer import Explorer
from lookaround_cli.policy.interface import SimBackend
from lookaround_cli.policy.observation import ObservationBuilder
from lookaround_cli.policy.rewards import RewardTracker
from lookaround_cli.policy.scenes import SceneRef


def make_sim_explorer(scene: Any, key: str, config: ExplorerConfig, sensor: SensorConfig, cache: ViewCache | None,
                      detector: OnlineDetector | None = None, **kw: Any) -> Explorer:
    """An :class:`Explorer` over the built-in simulator for one scene.

    Args:
        scene: the scene.
        key: its name (detection-cache key).
        config: explorer settings.
        sensor: camera settings.
        cache: per-view cache or None.
        detector: an online detector to reuse (default: made from ``config.detector``).
        **kw: passed to :class:`Explorer` (``on_frame``, ``trace``).
    """
    from lookaround_cli.sim.simulator import SimConfig

    color = sensor.color if sensor.color is not None else config.detector.spec != GT_NOISY
    backend = SimBackend(scene, SimConfig(width=sensor.width, height=sensor.height, noise=sensor.noise, seed=sensor.seed),
                         scene_key=key, color=color)
    if detector is None or config.detector.spec == GT_NOISY:
        detector = make_online_detector(config.detector, scene.instance_class_lut(), len(scene.classes),
                                        backend.intrinsics, tuple(scene.classes), scene, min_score=config.map_score_threshold)
    return Explorer(backend, detector, config, len(scene.classes), cache, **kw)


class ExploreEnv(gym.Env):
    """Goals as macro-actions in simulator scenes.

    Args:
        scenes: scene references (or loaded scenes).
        config: explorer settings (goal interval, episode length, rewards, observation, detector).
        sensor: camera settings (image size, noise, seed).
        scene_cache_dir: where generated scenes are stored between runs (None: in memory).
        render_mode: ``rgb_array`` renders the observation as a picture.

    Observation space: ``Box(0, 255, (5, S, S), uint8)``; action space: ``Box(-1, 1, (2,), float32)``.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, scenes: Sequence[SceneRef | Any], config: ExplorerConfig | None = None,
                 sensor: SensorConfig | None = None, scene_cache_dir: str | None = None,
                 render_mode: str | None = None) -> None:
        super().__init__()
        if not scenes:
            raise ValueError("ExploreEnv needs at least one scene")
        self.scenes = list(scenes)
        self.config = config or ExplorerConfig()
        self.sensor = sensor or SensorConfig()
        self.scene_cache_dir = scene_cache_dir
        self.render_mode = render_mode
        self.observation_space = observation_space(self.config.observation)
        self.action_space = ACTION_SPACE
        self.builder = ObservationBuilder(self.config.observation, self.config.occupancy.cell_m)
        self.cache = ViewCache(self.config.detector.cache_max_views) if self.config.detector.cache else None
        self.rewards = RewardTracker(self.config.reward)
        self._explorers: dict[int, Explorer] = {}
        self._shared_detector: OnlineDetector | None = None
        self._ex: Explorer | None = None
        self._last_obs: np.ndarray | None = None
        self._seeded = False
        self.episode_return = 0.0

    # ------------------------------------------------------------------------ helpers
    def _explorer(self, i: int) -> Explorer:
        if i not in self._explorers:
            ref = self.scenes[i]
            if isinstance(ref, SceneRef):
                from pathlib import Path

                scene = ref.load(Path(self.scene_cache_dir) if self.scene_cache_dir else None)
                key = ref.key
            else:
                scene = ref
                key = f"{scene.meta.get('style', 'scene')}:{scene.meta.get('seed', i)}"
            ex = make_sim_explorer(scene, key, self.config, self.sensor, self.cache, self._shared_detector)
            if self.config.detector.spec != GT_NOISY:
                self._shared_detector = ex.detector
            self._explorers[i] = ex
        return self._explorers[i]

    @property
    def explorer(self) -> Explorer:
        """The explorer of the current episode."""
        assert self._ex is not None, "call reset() first"
        return self._ex

    # ------------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode.

        ``options``: ``scene`` (index into ``scenes``), ``start`` ((x, y, yaw) start pose).
        """
        if seed is None and not self._seeded:
            seed = int(self.sensor.seed)
        super().reset(seed=seed)
        self._seeded = True
        options = options or {}
        i = int(options["scene"]) if options.get("scene") is not None else int(self.np_random.integers(len(self.scenes)))
        ex = self._explorer(i)
        start = AgentState(*[float(v) for v in options["start"]]) if options.get("start") is not None else None
        ex.reset(start, seed=int(self.np_random.integers(2**31 - 1)))
        self._ex = ex
        assert ex.map is not None  # reset() builds the map
        self.rewards.reset(ex.map)
        self.episode_return = 0.0
        obs = self.builder.build(ex.map, ex.pose)
        self._last_obs = obs
        return obs, {"scene": ex.backend.scene_key, "frames": 0}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        ex = self.explorer
        goal = self.builder.goal_from_action(action, ex.pose)
        ms = ex.drive(goal)
        assert ex.map is not None
        r = self.rewards.reward(ex.map)
        self.episode_return += r
        truncated = ex.done
        obs = self.builder.build(ex.map, ex.pose)
        self._last_obs = obs
        info: dict[str, Any] = {"frames": ms.steps, "status": ms.status, "goal": goal, "collisions": ms.collisions}
        if truncated:
            info["episode_metrics"] = dict(ex.map.metrics(), scene=ex.backend.scene_key, steps=ex.steps)
        return obs, float(r), False, bool(truncated), info

    def render(self) -> np.ndarray | None:
        """The last observation as an RGB picture (``rgb_array`` mode)."""
        if self._last_obs is None:
            return None
        from lookaround_cli.policy.pictures import observation_picture

        return observation_picture(self._last_obs)

    def cache_stats(self) -> dict[str, float]:
        """Detection-cache hits, misses and size."""
        if self.cache is None:
            return {"hits": 0, "misses": 0, "views": 0, "hit_rate": 0.0}
        return {"hits": self.cache.hits, "misses": self.cache.misses, "views": len(self.cache), "hit_rate": self.cache.hit_rate}


def _make_env(scenes: list[SceneRef], config: ExplorerConfig, sensor: SensorConfig, scene_cache_dir: str | None) -> gym.Env:
    import torch

    torch.set_num_threads(1)
    return ExploreEnv(scenes, config, sensor, scene_cache_dir)


def env_factories(scenes: list[SceneRef], config: ExplorerConfig, sensor: SensorConfig, n: int,
                  scene_cache_dir: str | None = None) -> list[Callable[[], gym.Env]]:
    """``n`` picklable environment constructors with distinct seeds (for Dummy/SubprocVecEnv)."""
    from dataclasses import replace

    return [functools.partial(_make_env, scenes, config, replace(sensor, seed=sensor.seed + 1000 * k), scene_cache_dir)
            for k in range(n)]


def make_vec_env(scenes: list[SceneRef], config: ExplorerConfig, sensor: SensorConfig, n: int = 1, vec: str = "dummy",
                 scene_cache_dir: str | None = None):
    """A stable-baselines3 VecEnv of ``n`` :class:`ExploreEnv` (``vec``: ``dummy`` or ``subproc``)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = env_factories(scenes, config, sensor, n, scene_cache_dir)
    if vec == "subproc":
        return SubprocVecEnv(fns, start_method="spawn")
    return DummyVecEnv(fns)
