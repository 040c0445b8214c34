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

Mean-goal collapse (issue 20) and its fix: with raw logits, a freshly initialised heat map is
nearly flat (logit std about 0.2 over the 1024 cells, ``beta = 1``), so its soft-argmax is the centroid
of the window, i.e. the robot itself (median 0.5-0.9 m away, nearly the same point whatever the
maps show), and PPO barely sharpens it (the shipped 40k-step policy, lr 3e-4, moved ``log_beta``
by 0.008; its mean goal is still a median 0.77 m from the robot on ``target:200-201``): only the
Gaussian's std makes the robot move. ``heat_norm=True`` standardises the logits over the window (zero mean, unit std
per observation) before the learnt temperature ``exp(log_beta)``, initialised at
``log_beta_init`` (ln 4 for new runs), and its CoordConv weights start at zero, so that at
initialisation the goal map follows the maps, not the coordinate ramps (with them, every
observation's mean goal was the same corner of the window). Together: a fresh network's mean goals
lie metres from the robot and move with the observation (three seeds, held-out ``shifted`` and
``target`` scenes: median 1.5-5 m, offset std 1-2.5 m per axis, against 0.5-0.9 m and under 0.25 m
with raw logits; ``benchmarks/goal_spread.py``). Policy
files written before this keep ``heat_norm=False`` (their ``policy_kwargs`` do not name it) and act
exactly as before.
"""

from __future__ import annotations

from typing import Any, cast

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
        heat_norm: standardise the goal logits over the window before the temperature, and start
            the CoordConv weights at zero (the fix of the mean-goal collapse; False: the network of
            policies trained before it).
        log_beta_init: initial log temperature of the goal map.

    Shapes: input (B, C, S, S) float in [0, 1]; output (B, 2 + value_dim), the first two entries
    the soft-argmax goal (x right, y up) in [-1, 1].
    """

    goal_xy: torch.Tensor  # (S/4 * S/4, 2) buffer: the goal cell centres
    coords: torch.Tensor  # (1, 2, S, S) buffer: CoordConv channels

    def __init__(self, observation_space: gym.spaces.Box, width: int = 32, value_dim: int = 128,
                 heat_norm: bool = False, log_beta_init: float = 0.0) -> None:
        super().__init__(observation_space, features_dim=2 + value_dim)
        self.heat_norm = bool(heat_norm)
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
        self.log_beta = nn.Parameter(torch.full((), float(log_beta_init)))
        self.value = nn.Sequential(nn.AdaptiveAvgPool2d(4), nn.Flatten(), nn.Linear(w2 * 16, value_dim), nn.ReLU())
        q = s // 4
        centres = (torch.arange(q, dtype=torch.float32) * 2 + 1) / q - 1  # cell centres in [-1, 1]
        gy, gx = torch.meshgrid(-centres, centres, indexing="ij")  # row 0 is north (y = +1)
        self.register_buffer("goal_xy", torch.stack([gx.reshape(-1), gy.reshape(-1)], 1), persistent=False)
        full = (torch.arange(s, dtype=torch.float32) * 2 + 1) / s - 1
        fy, fx = torch.meshgrid(-full, full, indexing="ij")
        self.register_buffer("coords", torch.stack([fx, fy])[None], persistent=False)

    def zero_coord_weights(self) -> None:
        """Start the CoordConv weights at 0 (``heat_norm`` networks).

        Otherwise the coordinate ramps outweigh the maps at initialisation and every observation's
        mean goal is the same corner of the window. Called after SB3's orthogonal initialisation.
        """
        with torch.no_grad():
            first = cast(nn.Conv2d, self.trunk[0])
            first.weight[:, first.in_channels - 2:] = 0.0

    def heatmap(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Goal logits (B, S/4 * S/4) and trunk features (B, 2*width, S/4, S/4)."""
        x = torch.cat([obs, self.coords.expand(obs.shape[0], -1, -1, -1)], dim=1)
        h = self.trunk(x)
        z = self.heat(h).flatten(1)
        if self.heat_norm:  # scale-free logits: the temperature alone sets how peaked the goal map is
            z = (z - z.mean(dim=1, keepdim=True)) / (z.std(dim=1, keepdim=True) + 1e-6)
        return z * self.log_beta.exp(), h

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
        for ex in {id(m): m for m in (self.features_extractor, self.pi_features_extractor)}.values():
            if getattr(ex, "heat_norm", False):
                cast(GoalMapExtractor, ex).zero_coord_weights()  # after the orthogonal init that _build applies
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]
