"""The robot's planar state and discrete actions, shared by the simulator (which moves the robot)
and the policy (which plans with them).

A pose is the planar pose of ``base_link`` in the world frame (z up, REP-103): position in metres,
heading ``yaw`` in radians from +x towards +y.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class Action(IntEnum):
    """Discrete actions (the paper's action set plus stop)."""

    STOP = 0
    FORWARD = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3


@dataclass(frozen=True)
class AgentState:
    """Planar pose of ``base_link`` in the world: position (m) and heading ``yaw`` (rad, from +x towards +y)."""

    x: float
    y: float
    yaw: float

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class MoveResult:
    """What one action did.

    Attributes:
        action: the action.
        collided: the motion was stopped by an obstacle.
        moved_m: distance actually travelled (m).
        state: the pose afterwards.
    """

    action: Action
    collided: bool
    moved_m: float
    state: AgentState


def wrap_angle(a: float) -> float:
    """Angle wrapped into [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi
