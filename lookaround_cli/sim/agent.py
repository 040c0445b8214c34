"""The simulated robot: a cylinder on the navigable floor with discrete actions, and its camera mount.

Frames (ROS REP-103/105): ``base_link`` on the floor under the robot's centre, x forward, y left,
z up; ``camera_link`` at the camera's height above ``base_link`` (pitched down by the mount
angle), same axis convention; ``camera_color_optical_frame`` is ``camera_link`` rotated into the
OpenCV optical convention (x right, y down, z forward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from lookaround_cli.core.robot import Action, AgentState, MoveResult, wrap_angle
from lookaround_cli.errors import InputError
from lookaround_cli.sim.navigation import NavGrid

#: Rotation taking optical-frame vectors into ``camera_link`` (columns: optical x, y, z in link axes).
R_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass
class AgentConfig:
    """Agent body and motion.

    Attributes:
        radius_m: cylinder radius (m).
        height_m: cylinder height (m); obstacles up to this height block the agent.
        forward_m: forward step (m).
        turn_deg: turn step (degrees).
        actuation_noise: add noise to every motion.
        forward_noise_std_m: standard deviation of the forward step length (m).
        lateral_noise_std_m: standard deviation of the sideways drift per forward step (m).
        turn_noise_std_deg: standard deviation of the heading change per action (degrees).
        collision_step_m: spacing of the collision checks along a motion (m).
    """

    radius_m: float = 0.18
    height_m: float = 1.25
    forward_m: float = 0.25
    turn_deg: float = 30.0
    actuation_noise: bool = False
    forward_noise_std_m: float = 0.02
    lateral_noise_std_m: float = 0.01
    turn_noise_std_deg: float = 1.5
    collision_step_m: float = 0.01


def base_pose(state: AgentState, floor_z: float = 0.0) -> np.ndarray:
    """(4, 4) ``T_world_base`` of a planar state."""
    c, s = math.cos(state.yaw), math.sin(state.yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = (state.x, state.y, floor_z)
    return T


def camera_mount(height_m: float, pitch_deg: float = 0.0, forward_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Static transforms of the camera mount.

    Args:
        height_m: camera height above the floor (m).
        pitch_deg: downward tilt (degrees).
        forward_m: camera offset ahead of the robot's centre (m).

    Returns:
        ``T_base_link`` and ``T_link_optical``, (4, 4) each.
    """
    p = math.radians(pitch_deg)
    c, s = math.cos(p), math.sin(p)
    T_bl = np.eye(4)
    T_bl[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]  # rotation about +y: positive pitch looks down
    T_bl[:3, 3] = (forward_m, 0.0, height_m)
    T_lo = np.eye(4)
    T_lo[:3, :3] = R_LINK_OPTICAL
    return T_bl, T_lo


class Agent:
    """A cylinder that moves on a :class:`NavGrid` with discrete actions.

    Args:
        nav: the scene's navigable floor (ground truth, for collisions only).
        config: body and motion.
        rng: random generator (actuation noise).
    """

    def __init__(self, nav: NavGrid, config: AgentConfig | None = None, rng: np.random.Generator | None = None) -> None:
        self.nav = nav
        self.config = config or AgentConfig()
        self.rng = rng or np.random.default_rng()
        self.state = AgentState(0.0, 0.0, 0.0)

    def can_stand(self, xy: np.ndarray) -> np.ndarray:
        """(N,) bool: may the agent's centre be at each (N, 2) point."""
        return self.nav.is_free(np.atleast_2d(xy), self.config.radius_m)

    def reset(self, state: AgentState) -> AgentState:
        """Put the agent at ``state``.

        Raises:
            InputError: if the agent does not fit there.
        """
        if not self.can_stand(state.xy)[0]:
            raise InputError(f"start pose ({state.x:.2f}, {state.y:.2f}) is not on free navigable floor for radius {self.config.radius_m} m")
        self.state = replace(state, yaw=wrap_angle(state.yaw))
        return self.state

    def random_state(self) -> AgentState:
        """A random free position with a random heading."""
        xy = self.nav.sample(self.rng, self.config.radius_m, 1)[0]
        return AgentState(float(xy[0]), float(xy[1]), float(self.rng.uniform(-math.pi, math.pi)))

    def step(self, action: Action | int) -> MoveResult:
        """Apply one action; forward motion stops at the last collision-free point."""
        a = Action(int(action))
        cfg = self.config
        st = self.state
        noise = cfg.actuation_noise
        if a == Action.STOP:
            return MoveResult(a, False, 0.0, st)
        if a in (Action.TURN_LEFT, Action.TURN_RIGHT):
            dyaw = math.radians(cfg.turn_deg) * (1 if a == Action.TURN_LEFT else -1)
            if noise:
                dyaw += math.radians(cfg.turn_noise_std_deg) * self.rng.standard_normal()
            self.state = AgentState(st.x, st.y, wrap_angle(st.yaw + dyaw))
            return MoveResult(a, False, 0.0, self.state)
        dist, lat, dyaw = cfg.forward_m, 0.0, 0.0
        if noise:
            dist += cfg.forward_noise_std_m * self.rng.standard_normal()
            lat = cfg.lateral_noise_std_m * self.rng.standard_normal()
            dyaw = math.radians(cfg.turn_noise_std_deg) * self.rng.standard_normal()
        c, s = math.cos(st.yaw), math.sin(st.yaw)
        delta = np.array([c * dist - s * lat, s * dist + c * lat])
        length = float(np.linalg.norm(delta))
        n = max(int(math.ceil(length / cfg.collision_step_m)), 1)
        f = np.arange(1, n + 1) / n
        pts = st.xy[None, :] + f[:, None] * delta[None, :]
        ok = self.can_stand(pts)
        collided = not bool(ok.all())
        k = int(np.argmin(ok)) if collided else n  # samples before the first blocked one
        end = pts[k - 1] if k > 0 else st.xy
        self.state = AgentState(float(end[0]), float(end[1]), wrap_angle(st.yaw + dyaw))
        return MoveResult(a, collided, float(np.linalg.norm(end - st.xy)), self.state)
