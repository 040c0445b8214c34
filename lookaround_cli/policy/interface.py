"""The environment interface the exploration code drives: a small :class:`ExplorationBackend` Protocol.

Everything above it (maps, detections, goal policies, the gymnasium environment, the online
runner) only sees :class:`SensorFrame` objects and sends the paper's three motion primitives, so
other robots and simulators plug in by implementing four members:

* ``intrinsics`` / ``floor_z`` / ``agent_radius_m`` / ``turn_deg`` / ``scene_key``: the camera
  model (pinhole, OpenCV convention), the floor height in the world frame (z up), the body radius
  the planner keeps from obstacles, the turn step, and a string naming the place (used to key the
  detection cache; ``""`` disables caching);
* ``reset(start, seed) -> SensorFrame``: start an episode (optionally at a planar pose) and return
  the first frame;
* ``step(action) -> SensorFrame``: apply ``Action.FORWARD`` / ``TURN_LEFT`` / ``TURN_RIGHT`` and
  return the next frame (with ``collided`` set when the motion was blocked).

A **Habitat adapter** wraps ``habitat_sim.Simulator``: ``step`` calls ``sim.step("move_forward" |
"turn_left" | "turn_right")``, converts the depth sensor to float metres and the OpenGL camera pose
(y up, looking down -z) to ``T_world_cam`` in the OpenCV optical frame with world z up (DESIGN.md:
converted at the boundary, never later), and returns the semantic sensor as ``ground_truth`` only
if the stand-in detector is wanted. A **robot bridge** (ROS 2) publishes a short ``cmd_vel``
motion or a Nav2 ``DriveOnHeading`` / ``Spin`` goal per primitive, waits for it to finish, and
returns the next synchronised colour/depth pair with the camera pose from TF (``map`` ->
optical frame); ``ground_truth`` stays None and a checkpoint detector is used. Poses must be
what the robot itself knows (odometry/SLAM): the maps the policy sees are built from them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from lookaround_cli.core.robot import Action, AgentState
from lookaround_cli.geometry.camera import Intrinsics


@dataclass
class SensorFrame:
    """What the robot's sensors deliver after an action.

    Attributes:
        rgb: (H, W, 3) uint8 colour, or None from a backend asked for depth only.
        depth: (H, W) float32 depth registered to the colour image (m), 0 = invalid.
        T_world_cam: (4, 4) camera-to-world pose (OpenCV optical frame, world z up), as the robot
            knows it.
        stamp_ns: timestamp (ns).
        state: planar pose of the robot base (x, y in m, yaw in rad).
        step: actions taken in this episode before this frame.
        collided: the last motion was blocked.
        ground_truth: simulator-only payload (e.g. the simulator's observation with instance
            ids). It feeds the stand-in detector and the log's ground truth, never the policy's
            observation.
    """

    rgb: np.ndarray | None
    depth: np.ndarray
    T_world_cam: np.ndarray
    stamp_ns: int
    state: AgentState
    step: int
    collided: bool = False
    ground_truth: Any | None = None


@runtime_checkable
class ExplorationBackend(Protocol):
    """A simulator or robot the exploration code can drive (see the module docstring)."""

    @property
    def intrinsics(self) -> Intrinsics: ...

    @property
    def floor_z(self) -> float: ...

    @property
    def agent_radius_m(self) -> float: ...

    @property
    def turn_deg(self) -> float: ...

    @property
    def scene_key(self) -> str: ...

    def reset(self, start: AgentState | None = None, seed: int | None = None) -> SensorFrame:
        """Start an episode at ``start`` (default: the backend's choice) and return the first frame."""
        ...

    def step(self, action: Action) -> SensorFrame:
        """Apply one motion primitive and return the next frame."""
        ...


class SimBackend:
    """:class:`ExplorationBackend` over the built-in simulator.

    Args:
        scene: the scene.
        config: simulator options.
        scene_key: name of the scene for the detection cache (default: style and seed).
        color: render the colour image; False renders depth and labels only (about twice as
            fast; enough for the ``gt-noisy`` stand-in detector), and frames carry ``rgb=None``.
    """

    def __init__(self, scene: Any, config: Any = None, scene_key: str | None = None, color: bool = True) -> None:
        from dataclasses import replace

        from lookaround_cli.sim.simulator import Simulator

        self.scene = scene
        self.color = bool(color)
        if not self.color:
            # No colour: no shading, and no colour noise on the (absent) image.
            scene = replace(scene, color_noise=replace(scene.color_noise, enabled=False))
        self.sim = Simulator(scene, config)
        if not self.color:
            self.sim.renderer.config.shading = False
        self._key = scene_key if scene_key is not None else \
            f"{scene.meta.get('style', 'scene')}:{scene.meta.get('seed', id(scene))}"

    @property
    def intrinsics(self) -> Intrinsics:
        return self.sim.intrinsics

    @property
    def floor_z(self) -> float:
        return float(self.scene.floor_z)

    @property
    def agent_radius_m(self) -> float:
        return float(self.sim.agent.config.radius_m)

    @property
    def turn_deg(self) -> float:
        return float(self.sim.agent.config.turn_deg)

    @property
    def scene_key(self) -> str:
        return self._key

    def _frame(self, obs: Any, collided: bool = False) -> SensorFrame:
        return SensorFrame(obs.rgb, obs.depth, obs.T_world_cam, int(obs.stamp_ns), self.sim.state, int(obs.step),
                           collided, obs)

    def reset(self, start: AgentState | None = None, seed: int | None = None) -> SensorFrame:
        """Start an episode; with ``seed`` the start pose and the sensor noise are reproducible."""
        if seed is not None:
            from lookaround_cli.sim.noise import NoisePool

            self.sim.agent.rng = np.random.default_rng([int(seed), 1])
            if self.sim.config.noise:
                self.sim.noise_pool = NoisePool(np.random.default_rng([int(seed), 4]), 1 << 20)
        return self._frame(self.sim.reset(start))

    def step(self, action: Action) -> SensorFrame:
        obs, move = self.sim.step(action)
        return self._frame(obs, move.collided)
