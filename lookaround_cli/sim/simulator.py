"""The simulator: a scene, the renderer, the agent and the sensor noise together.

Each step renders what the robot's RGB-D camera sees; ground truth (clean depth, instance and class
ids per pixel) comes with every observation for evaluation and for the recorder, and is never
part of what a policy sees unless asked for (see :mod:`lookaround_cli.sim.env`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lookaround_cli.core.robot import Action, AgentState, MoveResult
from lookaround_cli.errors import InputError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.sim.agent import Agent, AgentConfig, base_pose, camera_mount
from lookaround_cli.sim.noise import NoisePool, apply_color_noise, apply_depth_noise
from lookaround_cli.sim.renderer import RenderConfig, Renderer
from lookaround_cli.sim.scene import Scene

#: Default start of simulated time (2023-11-14T22:13:20Z), so stamps look like a real log's.
DEFAULT_START_NS = 1_700_000_000_000_000_000


@dataclass
class SimConfig:
    """Simulator options; None means "use the scene style's value".

    Attributes:
        width, height: image size (px).
        hfov_deg: horizontal field of view (degrees).
        camera_height_m: camera height above the floor (m).
        camera_pitch_deg: downward camera tilt (degrees).
        agent: agent body and motion.
        noise: apply the scene style's sensor noise.
        depth_noise, color_noise: override ``noise`` for one sensor (None: follow ``noise``); e.g.
            noise-free depth with a noisy colour camera, as in the paper's Habitat setting.
        shadows: shadow rays (None: the scene's lighting setting).
        frame_period_ns: simulated time between steps (ns).
        start_ns: stamp of the first observation (ns).
        seed: seed of the noise and of random start poses.
    """

    width: int = 320
    height: int = 240
    hfov_deg: float | None = None
    camera_height_m: float | None = None
    camera_pitch_deg: float | None = None
    agent: AgentConfig = field(default_factory=AgentConfig)
    noise: bool = True
    depth_noise: bool | None = None
    color_noise: bool | None = None
    shadows: bool | None = None
    frame_period_ns: int = 100_000_000
    start_ns: int = DEFAULT_START_NS
    seed: int = 0


@dataclass
class Observation:
    """What the camera delivers at one step, plus ground truth.

    Attributes:
        rgb: (H, W, 3) uint8 colour (with sensor noise when enabled); None when the renderer does not
            shade (``RenderConfig.shading`` off: depth-only simulation).
        depth: (H, W) float32 depth (m), 0 = invalid (with sensor noise when enabled).
        T_world_cam: (4, 4) optical-frame camera-to-world pose (ground truth).
        T_world_base: (4, 4) ``base_link`` pose (ground truth).
        stamp_ns: simulated time (ns).
        step: step index.
        depth_clean: (H, W) float32 noise-free depth (m), 0 = no surface.
        instance: (H, W) int32 instance ids (0 = none).
        class_id: (H, W) uint8 task class ids (0 = background).
    """

    rgb: np.ndarray | None
    depth: np.ndarray
    T_world_cam: np.ndarray
    T_world_base: np.ndarray
    stamp_ns: int
    step: int
    depth_clean: np.ndarray
    instance: np.ndarray
    class_id: np.ndarray


class Simulator:
    """Drive an agent through a scene and render its camera.

    Args:
        scene: the scene (with its navigable floor).
        config: options.

    Raises:
        InputError: if the scene has no navigable floor.
    """

    def __init__(self, scene: Scene, config: SimConfig | None = None) -> None:
        if scene.nav is None:
            raise InputError("the scene has no navigable-floor grid; regenerate or re-import it")
        self.scene = scene
        self.config = cfg = config or SimConfig()
        self.rng = np.random.default_rng(cfg.seed)
        self.noise_pool: NoisePool | None = None
        cam = scene.camera
        self.hfov_deg = float(cfg.hfov_deg if cfg.hfov_deg is not None else cam.hfov_deg)
        self.camera_height_m = float(cfg.camera_height_m if cfg.camera_height_m is not None else cam.height_m)
        self.camera_pitch_deg = float(cfg.camera_pitch_deg if cfg.camera_pitch_deg is not None else cam.pitch_deg)
        if not 1.0 <= self.hfov_deg < 179.0:
            raise InputError(f"horizontal field of view {self.hfov_deg} degrees is outside 1..179")
        if cfg.width < 8 or cfg.height < 8:
            raise InputError(f"image size {cfg.width}x{cfg.height} is too small")
        self.intrinsics = Intrinsics.from_hfov(math.radians(self.hfov_deg), int(cfg.width), int(cfg.height))
        self.T_base_link, self.T_link_optical = camera_mount(self.camera_height_m, self.camera_pitch_deg)
        self.T_base_cam = self.T_base_link @ self.T_link_optical
        self.renderer = Renderer(scene, RenderConfig(shadows=cfg.shadows))
        self.agent = Agent(scene.nav, cfg.agent, np.random.default_rng([cfg.seed, 1]))
        self.step_count = 0
        self._prev_T: np.ndarray | None = None

    @property
    def state(self) -> AgentState:
        return self.agent.state

    def camera_pose(self, state: AgentState | None = None) -> np.ndarray:
        """(4, 4) ``T_world_cam`` of the optical frame for a planar state (default: the current one)."""
        return base_pose(state or self.agent.state, self.scene.floor_z) @ self.T_base_cam

    def stamp_ns(self, step: int | None = None) -> int:
        return int(self.config.start_ns + (self.step_count if step is None else step) * self.config.frame_period_ns)

    def reset(self, state: AgentState | None = None) -> Observation:
        """Start an episode at ``state`` (default: a random free pose) and observe."""
        self.agent.reset(state if state is not None else self.agent.random_state())
        self.step_count = 0
        self._prev_T = None
        return self.observe()

    def step(self, action: Action | int) -> tuple[Observation, MoveResult]:
        """Apply an action, advance time by one frame and observe."""
        res = self.agent.step(action)
        self.step_count += 1
        return self.observe(), res

    def observe(self) -> Observation:
        """Render the current view (with motion blur from the previous one, for styles that have it)."""
        T = self.camera_pose()
        obs = self.render_at(T, self.stamp_ns(), self.step_count, base_pose(self.agent.state, self.scene.floor_z),
                             prev_T_world_cam=self._prev_T)
        self._prev_T = T
        return obs

    def motion_blur_px(self, T_prev: np.ndarray, T_now: np.ndarray) -> float:
        """Horizontal blur length (px) of a frame whose camera turned from ``T_prev`` to ``T_now``.

        The turn is assumed uniform over one frame period; the shutter is open for the style's
        ``exposure_s`` of it, so the image smears over ``fx * angle * exposure_s / period`` pixels.
        """
        vs = self.scene.view
        if vs is None or vs.exposure_s <= 0:
            return 0.0
        R = np.asarray(T_prev, float)[:3, :3].T @ np.asarray(T_now, float)[:3, :3]
        angle = abs(math.atan2(R[0, 2], R[2, 2]))  # about the optical y axis (the turn)
        return float(self.intrinsics.fx * angle * vs.exposure_s / (self.config.frame_period_ns * 1e-9))

    def render_at(self, T_world_cam: np.ndarray, stamp_ns: int = 0, step: int = 0,
                  T_world_base: np.ndarray | None = None, noise: bool | None = None,
                  prev_T_world_cam: np.ndarray | None = None) -> Observation:
        """Render an arbitrary camera pose (with the configured noise; ``noise`` overrides both sensors).

        ``prev_T_world_cam``, the pose one frame earlier, adds the motion blur of the turn between
        them (styles with a shutter time only).
        """
        out = self.renderer.render(T_world_cam, self.intrinsics)
        cfg = self.config
        base = cfg.noise if noise is None else noise
        noisy_depth = base if (noise is not None or cfg.depth_noise is None) else cfg.depth_noise
        noisy_color = base if (noise is not None or cfg.color_noise is None) else cfg.color_noise
        rgb, depth = out.rgb, out.depth
        if prev_T_world_cam is not None and rgb is not None:
            k = int(round(self.motion_blur_px(prev_T_world_cam, T_world_cam)))
            if k >= 2:
                import cv2

                rgb = cv2.blur(rgb, (k, 1))
        if (noisy_depth or noisy_color) and self.noise_pool is None:
            self.noise_pool = NoisePool(np.random.default_rng([cfg.seed, 4]), 1 << 20)
        pool = self.noise_pool
        if noisy_color and rgb is not None:
            assert pool is not None
            rgb = apply_color_noise(rgb, pool, self.scene.color_noise)
        if noisy_depth:
            assert pool is not None
            depth = apply_depth_noise(depth, pool, self.scene.depth_noise)
        else:
            d = self.scene.depth_noise
            depth = np.where((depth >= d.min_range_m) & (depth <= d.max_range_m), depth, np.float32(0))
        Tb = T_world_base if T_world_base is not None else T_world_cam @ np.linalg.inv(self.T_base_cam)
        return Observation(rgb, depth.astype(np.float32), np.asarray(T_world_cam, float), Tb, int(stamp_ns), int(step),
                           out.depth, out.instance, out.class_id)
