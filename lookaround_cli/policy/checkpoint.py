"""Goal-policy files: a small torch file with the network weights and the observation settings.

``policy.pt`` (written by :func:`export_policy`) holds::

    format, version        "lookaround-goal-policy", 1
    observation            ObservationConfig fields (the window the network was trained on)
    explorer               the training environment's settings (goal interval, rewards, detector...)
    policy_kwargs          GoalMapPolicy constructor arguments (log_std_init, extractor sizes)
    state_dict             network weights (float32)
    train                  provenance: command, scenes, steps, wall time

Training checkpoints are stable-baselines3 ``.zip`` files (with the optimiser state, for resuming);
:func:`load_policy` reads either.
"""

from __future__ import annotations

import io
import json
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from gymnasium import spaces

from lookaround_cli.bundled import find_bundled
from lookaround_cli.errors import InputError
from lookaround_cli.io.atomic import write_bytes_atomic
from lookaround_cli.policy.config import ObservationConfig
from lookaround_cli.policy.network import GoalMapPolicy
from lookaround_cli.policy.observation import CHANNELS

FORMAT = "lookaround-goal-policy"
VERSION = 1


def observation_space(cfg: ObservationConfig) -> spaces.Box:
    """``Box(0, 255, (C, S, S), uint8)``."""
    return spaces.Box(0, 255, (len(CHANNELS), cfg.size, cfg.size), np.uint8)


ACTION_SPACE = spaces.Box(-1.0, 1.0, (2,), np.float32)


class LoadedPolicy:
    """A goal policy ready for inference.

    Attributes:
        policy: the SB3 policy module (eval mode, CPU).
        observation: the observation settings it expects.
        meta: everything else in the file (explorer settings, provenance).
        source: where it was loaded from.
    """

    def __init__(self, policy: GoalMapPolicy, observation: ObservationConfig, meta: dict[str, Any], source: str) -> None:
        self.policy = policy.eval()
        self.observation = observation
        self.meta = meta
        self.source = source

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """(2,) action in [-1, 1]^2 for one (C, S, S) uint8 observation."""
        with torch.no_grad():
            a, _ = self.policy.predict(obs, deterministic=deterministic)
        return np.asarray(a, np.float32).reshape(2)


def obs_config_from(d: dict[str, Any]) -> ObservationConfig:
    """The :class:`ObservationConfig` a recorded config table describes (keys it does not know are left out)."""
    names = {f.name for f in fields(ObservationConfig)}
    return ObservationConfig(**{k: v for k, v in d.items() if k in names})


def export_policy(policy: GoalMapPolicy, observation: ObservationConfig, path: Path | str,
                  policy_kwargs: dict[str, Any] | None = None, explorer: dict[str, Any] | None = None,
                  train: dict[str, Any] | None = None) -> Path:
    """Write a policy file (atomically).

    Args:
        policy: the trained policy.
        observation: its observation settings.
        path: output ``.pt``.
        policy_kwargs: constructor arguments needed to rebuild it (JSON-serialisable).
        explorer: the environment settings it was trained in (JSON-serialisable).
        train: provenance.
    """
    state = {k: v.detach().cpu().clone() for k, v in policy.state_dict().items()
             if not (k.startswith("pi_features_extractor.") or k.startswith("vf_features_extractor."))}
    payload = {"format": FORMAT, "version": VERSION, "observation": asdict(observation),
               "policy_kwargs": policy_kwargs or {}, "explorer": explorer or {}, "train": train or {}, "state_dict": state}
    buf = io.BytesIO()
    torch.save(payload, buf)
    write_bytes_atomic(path, buf.getvalue())
    return Path(path)


def build_policy(observation: ObservationConfig, policy_kwargs: dict[str, Any]) -> GoalMapPolicy:
    """An untrained :class:`GoalMapPolicy` for the given observation settings."""
    kw = dict(policy_kwargs)
    return GoalMapPolicy(observation_space(observation), ACTION_SPACE, lambda _: 0.0, **kw)


def resolve_policy_path(spec: str | Path) -> Path:
    """A policy file from a CLI value: a ``.pt``/``.zip`` file, a training folder, or a bundled name.

    Raises:
        InputError: if nothing matches.
    """
    p = Path(spec)
    cands = [p, p / "policy.pt"]
    if not p.is_absolute() and len(p.parts) == 1:  # a bundled name (policies/NAME)
        cands += [b for b in (find_bundled(Path("policies") / str(spec) / "policy.pt"),
                              find_bundled(Path("policies") / f"{spec}.pt")) if b is not None]
    if p.is_dir() and not (p / "policy.pt").is_file():
        latest = p / "checkpoints" / "latest.zip"
        cands.insert(1, latest)
    for c in cands:
        if c.is_file():
            return c
    raise InputError(f"`policy` {spec}: no policy file there (expected a policy .pt, a training folder with policy.pt, "
                     f"random-goals, frontier, greedy-disagreement or untrained)")


def load_policy(spec: str | Path) -> LoadedPolicy:
    """Load a goal policy from a ``policy.pt``, an SB3 checkpoint ``.zip`` or a training folder.

    Raises:
        InputError: if the file is not a goal policy.
    """
    path = resolve_policy_path(spec)
    if path.suffix == ".zip":
        return _load_zip(path)
    from lookaround_cli.detection.checkpoint import torch_load_safe

    payload = torch_load_safe(path, "goal policy")
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise InputError(f"{path}: not a lookaround goal policy")
    if int(payload.get("version", 0)) > VERSION:
        raise InputError(f"{path}: policy format version {payload['version']} is newer than this tool; upgrade lookaround")
    obs_cfg = obs_config_from(payload["observation"])
    pol = build_policy(obs_cfg, payload.get("policy_kwargs", {}))
    missing, unexpected = pol.load_state_dict(payload["state_dict"], strict=False)
    missing = [k for k in missing if not (k.startswith("pi_features_extractor.") or k.startswith("vf_features_extractor."))]
    if missing or unexpected:
        raise InputError(f"{path}: policy weights do not match the network (missing {missing[:3]}, unexpected {unexpected[:3]})")
    meta = {k: v for k, v in payload.items() if k != "state_dict"}
    return LoadedPolicy(pol, obs_cfg, meta, str(path))


def _load_zip(path: Path) -> LoadedPolicy:
    from stable_baselines3 import PPO

    cfg_path = path.parent.parent / "config.json"
    if not cfg_path.is_file():
        raise InputError(f"{path}: checkpoint without {cfg_path} (its training configuration)")
    conf = json.loads(cfg_path.read_text())
    obs_cfg = obs_config_from(conf["explorer"]["observation"])
    try:
        model = PPO.load(path, device="cpu")
    except Exception as e:  # noqa: BLE001
        raise InputError(f"{path}: cannot read checkpoint ({type(e).__name__}: {e})") from None
    return LoadedPolicy(cast(GoalMapPolicy, model.policy), obs_cfg, {"explorer": conf.get("explorer", {}), "train": conf}, str(path))
