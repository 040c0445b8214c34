"""Exploration policies: Look Around (learned), random goals, frontier; PPO training; runners.

Modules (imports point one way: cli -> policy -> sim/detection -> mapping -> core; ``sim`` never
imports ``policy``):

- :mod:`.config`: typed settings with the paper's defaults (ObservationConfig, RewardConfig,
  DetectorConfig, ExplorerConfig, SensorConfig, PPOConfig, PPOTrainConfig).
- :mod:`.interface`: the :class:`~.interface.ExplorationBackend` Protocol (simulator, Habitat
  adapter, robot bridge) and :class:`~.interface.SimBackend`.
- :mod:`.detectors`: online detectors (``gt-noisy`` stand-in, checkpoints) and the per-view cache.
- :mod:`.state`: the robot's maps during an episode (occupancy + semantic voxel map).
- :mod:`.observation`: the policy's (C, S, S) uint8 top-down observation and action <-> goal.
- :mod:`.rewards`: disagreement / coverage / seal / curiosity rewards.
- :mod:`.explorer`: the macro-step engine (goal in, planner drives up to N steps).
- :mod:`.env`: the gymnasium environment (one step = one goal) and vectorised envs.
- :mod:`.network`: the CNN actor-critic (goal heat map + soft-argmax).
- :mod:`.checkpoint`: policy files (export / load).
- :mod:`.goals`: goal sources (baselines and learned policies).
- :mod:`.training`: PPO training with checkpoints, resume and curves.
- :mod:`.runner`: online runs that write robot logs, and evaluation.
- :mod:`.record`: ``sim record`` (a goal picker through the explorer, per-step goal schedule).
- :mod:`.replay`: replay of recorded datasets through the maps and a policy.
- :mod:`.planner`, :mod:`.baselines`: the planner and the classic goal pickers (simulator issue).
"""
