"""A gymnasium environment around the simulator: one step = one primitive action.

Observations are what the robot has: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres
(0 = invalid) and ``pose`` (4, 4) float32 ``T_world_cam`` (OpenCV optical frame, world z up).
Ground truth (``instance`` and ``semantic`` id images) is added only when the environment is
created with ``ground_truth=True``, for evaluation; policies must not see it. The reward is 0:
the policy issue wraps this environment with goals as macro-actions and the disagreement reward.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lookaround_cli.core.robot import Action, AgentState
from lookaround_cli.sim.scene import Scene
from lookaround_cli.sim.simulator import Observation, SimConfig, Simulator


class SimEnv(gym.Env):
    """Gymnasium environment of one scene.

    Args:
        scene: a :class:`Scene` or a scene folder.
        config: simulator options.
        ground_truth: add ``instance`` (int32) and ``semantic`` (uint8) images to observations.
        max_steps: episode length (the paper: 300).
        stop_ends_episode: the STOP action terminates the episode.

    Observation space: ``Dict(rgb, depth, pose[, instance, semantic])``; action space:
    ``Discrete(4)`` (0 stop, 1 forward, 2 turn left, 3 turn right). ``info`` carries ``collided``,
    ``state`` (x, y, yaw), ``stamp_ns`` and ``intrinsics``.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, scene: Scene | str | Path, config: SimConfig | None = None, ground_truth: bool = False,
                 max_steps: int = 300, stop_ends_episode: bool = True, render_mode: str | None = None) -> None:
        super().__init__()
        self.scene = scene if isinstance(scene, Scene) else Scene.load(scene)
        self.sim = Simulator(self.scene, config)
        self.ground_truth = ground_truth
        self.max_steps = int(max_steps)
        self.stop_ends_episode = stop_ends_episode
        self.render_mode = render_mode
        h, w = self.sim.intrinsics.height, self.sim.intrinsics.width
        obs: dict[str, spaces.Space] = {
            "rgb": spaces.Box(0, 255, (h, w, 3), np.uint8),
            "depth": spaces.Box(0.0, 65.535, (h, w), np.float32),  # the 16-bit millimetre range
            "pose": spaces.Box(-1e4, 1e4, (4, 4), np.float32),
        }
        if ground_truth:
            obs["instance"] = spaces.Box(0, np.iinfo(np.int32).max, (h, w), np.int32)
            obs["semantic"] = spaces.Box(0, len(self.scene.classes), (h, w), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Discrete(len(Action))
        self._last: Observation | None = None
        self._steps = 0

    @property
    def intrinsics(self):
        return self.sim.intrinsics

    def _obs(self, o: Observation) -> dict[str, np.ndarray]:
        assert o.rgb is not None  # the observation space has colour: the env's simulator shades
        d = {"rgb": o.rgb, "depth": o.depth, "pose": o.T_world_cam.astype(np.float32)}
        if self.ground_truth:
            d["instance"] = o.instance
            d["semantic"] = o.class_id
        return d

    def _info(self, o: Observation, collided: bool = False) -> dict[str, Any]:
        s = self.sim.state
        return {"collided": collided, "state": (s.x, s.y, s.yaw), "stamp_ns": o.stamp_ns,
                "intrinsics": self.sim.intrinsics, "T_world_base": o.T_world_base}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start an episode; ``options={"state": (x, y, yaw)}`` picks the start pose (default random)."""
        super().reset(seed=seed)
        if seed is not None:
            self.sim.agent.rng = np.random.default_rng(seed)
        state = None
        if options and options.get("state") is not None:
            state = AgentState(*[float(v) for v in options["state"]])
        o = self.sim.reset(state)
        self._last = o
        self._steps = 0
        return self._obs(o), self._info(o)

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        o, move = self.sim.step(int(action))
        self._last = o
        self._steps += 1
        terminated = bool(self.stop_ends_episode and int(action) == Action.STOP)
        truncated = self._steps >= self.max_steps
        return self._obs(o), 0.0, terminated, truncated, self._info(o, move.collided)

    def render(self) -> np.ndarray | None:
        """The last colour image (``rgb_array`` mode)."""
        return None if self._last is None else self._last.rgb
