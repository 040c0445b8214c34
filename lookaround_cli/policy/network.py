"""The Look Around actor-critic: a small fully convolutional network over the top-down maps.

Actor: a goal *heat map* over the observation window (CoordConv input, four convolutions with
growing dilation, a 1x1 logit layer at a quarter of the input resolution); the mean of the goal
distribution is the soft-argmax of that map, i.e. a continuous point of the window in
``[-1, 1]^2``, and a state-independent diagonal Gaussian around it is the policy (PPO's usual
continuous-action distribution). Scoring places rather than regressing coordinates from a
flattened image is what lets a small network learn "go where the maps say it is worth going" from
few samples, and transfers over positions. Critic: the same trunk, average-pooled to 4x4 and a
small MLP.

Sizes at the default 5 x 128 x 128 input: about 0.25 M parameters (1 MB as float32).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class GoalMapExtractor(BaseFeaturesExtractor):
    """Features: ``[goal_x, goal_y, value features...]``.

    Args:
        observation_space: ``Box(0, 255, (C, S, S), uint8)`` (SB3 divides by 255 before this).
        width: channels of the first convolution (the others use twice as many).
        value_dim: size of the critic's feature vector.

    Shapes: input (B, C, S, S) float in [0, 1]; output (B, 2 + value_dim), the first two entries
    the soft-argmax goal (x right, y up) in [-1, 1].
    """

    goal_xy: torch.Tensor  # (S/4 * S/4, 2) buffer: the goal cell centres
    coords: torch.Tensor  # (1, 2, S, S) buffer: CoordConv channels

    def __init__(self, observation_space: gym.spaces.Box, width: int = 32, value_dim: int = 128) -> None:
        super().__init__(observation_space, features_dim=2 + value_dim)
        c, s, s2 = observation_space.shape
        if s != s2 or s % 4:
            raise ValueError(f"observation must be square with a side divisible by 4, got {observation_space.shape}")
        w2 = 2 * width
        self.trunk = nn.Sequential(
            nn.Conv2d(c + 2, width, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(width, w2, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(w2, w2, 3, padding=2, dilation=2), nn.ReLU(),
            nn.Conv2d(w2, w2, 3, padding=4, dilation=4), nn.ReLU(),
        )
        self.heat = nn.Conv2d(w2, 1, 1)
        self.log_beta = nn.Parameter(torch.zeros(()))
        self.value = nn.Sequential(nn.AdaptiveAvgPool2d(4), nn.Flatten(), nn.Linear(w2 * 16, value_dim), nn.ReLU())
        q = s // 4
        centres = (torch.arange(q, dtype=torch.float32) * 2 + 1) / q - 1  # cell centres in [-1, 1]
        gy, gx = torch.meshgrid(-centres, centres, indexing="ij")  # row 0 is north (y = +1)
        self.register_buffer("goal_xy", torch.stack([gx.reshape(-1), gy.reshape(-1)], 1), persistent=False)
        full = (torch.arange(s, dtype=torch.float32) * 2 + 1) / s - 1
        fy, fx = torch.meshgrid(-full, full, indexing="ij")
        self.register_buffer("coords", torch.stack([fx, fy])[None], persistent=False)

    def heatmap(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Goal logits (B, S/4 * S/4) and trunk features (B, 2*width, S/4, S/4)."""
        x = torch.cat([obs, self.coords.expand(obs.shape[0], -1, -1, -1)], dim=1)
        h = self.trunk(x)
        return self.heat(h).flatten(1) * self.log_beta.exp(), h

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        logits, h = self.heatmap(obs)
        xy = torch.softmax(logits, dim=1) @ self.goal_xy
        return torch.cat([xy, self.value(h)], dim=1)


class TakeGoal(nn.Module):
    """The actor's mean action: the first two features (the soft-argmax goal)."""

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return latent[:, :2]


class GoalMapPolicy(ActorCriticPolicy):
    """SB3 actor-critic whose mean action is :class:`GoalMapExtractor`'s soft-argmax goal.

    Accepts the usual :class:`ActorCriticPolicy` arguments; defaults: the goal-map extractor, no
    hidden layers on the actor side, one 64-unit layer on the critic side.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", GoalMapExtractor)
        kwargs.setdefault("net_arch", dict(pi=[], vf=[64]))
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        self.action_net = TakeGoal()
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]
