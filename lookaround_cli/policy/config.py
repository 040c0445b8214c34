"""Typed configuration of the exploration policies, their environment and PPO training.

Defaults are the paper's where it gives one (goal every 20 steps, 300-step episodes, PPO with Adam
2.5e-5, gamma 0.99, entropy 0.001, value 0.5); the others are our choices and say so.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from lookaround_cli.errors import InputError
from lookaround_cli.mapping.config import MapConfig
from lookaround_cli.mapping.occupancy import OccupancyConfig

RewardKind = Literal["disagreement", "view-change", "coverage", "seal", "curiosity"]
REWARD_KINDS: tuple[str, ...] = ("disagreement", "view-change", "coverage", "seal", "curiosity")


@dataclass(frozen=True)
class ObservationConfig:
    """The policy's input: agent-centred, north-up top-down maps (see :mod:`.observation`).

    Attributes:
        size: side of the square maps (cells). 128 (our choice; the issue's example).
        cell_m: cell edge of the maps (m); must be an integer multiple of the occupancy grid's
            cell (5 cm). 0.15 m x 128 = a 19.2 m window, enough for an apartment seen from any
            corner (our choice).
        goal_range: goals lie within ``goal_range`` times the window's half-width of the agent,
            on each axis (1.0 = anywhere in the window).
        disagreement_full_scale: disagreement per cell (nats) mapped to 255; default log(7), the
            largest entropy of one instance over 6 classes plus background.
        heading_len_m: length of the heading tick drawn on the agent channel (m).
    """

    size: int = 128
    cell_m: float = 0.15
    goal_range: float = 1.0
    disagreement_full_scale: float = 1.9459101090932196
    heading_len_m: float = 0.6

    def __post_init__(self) -> None:
        if self.size < 36:
            raise InputError(f"observation size {self.size} is too small (at least 36 cells)")
        if not self.cell_m > 0:
            raise InputError(f"observation cell {self.cell_m} m must be positive")
        if not 0 < self.goal_range <= 1.0:
            raise InputError(f"goal_range {self.goal_range} must be in (0, 1]")

    @property
    def half_extent_m(self) -> float:
        """Half the window's side (m)."""
        return self.size * self.cell_m / 2.0


@dataclass(frozen=True)
class RewardConfig:
    """Reward of one macro-step: ``scale * (potential after - potential before)``.

    Potentials (each a function of the agent's own map, see :mod:`.rewards`):
    ``disagreement``: the paper's ``sum_ij H_t[i, j]`` in nats x m^2 (cell sum times the cell area);
    ``coverage``: explored area (m^2, NeuralSLAM-style); ``seal``: voxels whose best object-class
    score exceeds ``seal_threshold`` (SEAL's 0.9); ``curiosity``: voxels predicted as two or more
    object classes with probability >= ``curiosity_min_prob`` (Semantic Curiosity's inconsistent
    labels, voxel-level).

    ``view-change`` (issue 20, our choice) is not a potential: it rewards disagreement *between
    views* of the same object. Each macro-step, every map instance that was seen before and is now
    seen from a bearing sector it had not been seen from (:mod:`.views`) adds the increase of its
    entropy (nats) over the macro-step, ``max(H_after - H_before, 0)`` (``view_signed``: the signed
    change). A first sighting adds nothing, however uncertain its one detection is, so the robot
    is paid for views that contradict earlier ones, not for weak single detections. With the
    online map's ``map_score_threshold`` at the labeller's 0.5 only confident detections make
    instances at all.

    Attributes:
        kind: which potential.
        scale: multiplier (default per kind from :data:`DEFAULT_REWARD_SCALES` when None).
        seal_threshold: SEAL's confidence threshold.
        curiosity_min_prob: a class "was predicted" for a voxel if some observation gave it this.
        view_hfov_deg: ``view-change``: the camera's horizontal field of view (degrees).
        view_max_range_m: ``view-change``: the farthest centroid distance (m) that counts as a view.
        view_sectors: ``view-change``: bearing sectors around an instance.
        view_match_radius_m: ``view-change``: an instance is the same as one of the previous
            macro-step when their centroids are this close (m) (instance ids change as the map grows).
        view_signed: ``view-change``: reward the signed entropy change (agreeing views cost).
    """

    kind: str = "disagreement"
    scale: float | None = None
    seal_threshold: float = 0.9
    curiosity_min_prob: float = 0.5
    view_hfov_deg: float = 79.0
    view_max_range_m: float = 4.0
    view_sectors: int = 8
    view_match_radius_m: float = 0.5
    view_signed: bool = False

    def __post_init__(self) -> None:
        if self.kind not in REWARD_KINDS:
            raise InputError(f"unknown reward {self.kind!r}; choose one of: {', '.join(REWARD_KINDS)}")

    @property
    def resolved_scale(self) -> float:
        return float(self.scale if self.scale is not None else DEFAULT_REWARD_SCALES[self.kind])


#: Per-kind reward scales making one macro-step's reward about 0.1-1 (our choice).
DEFAULT_REWARD_SCALES: dict[str, float] = {"disagreement": 1.0, "view-change": 1.0, "coverage": 0.1, "seal": 0.01,
                                           "curiosity": 0.01}


@dataclass(frozen=True)
class DetectorConfig:
    """Detections while exploring.

    Attributes:
        spec: ``gt-noisy`` (simulator ground-truth instance masks with
            :class:`~lookaround_cli.mapping.noise.ViewDependentNoise` class noise, a stand-in
            detector) or a detector checkpoint path.
        cache: cache detections per (scene, quantised camera pose): a revisited view costs nothing.
        cache_xy_m: position quantum of the cache key (m).
        cache_yaw_deg: heading quantum of the cache key (degrees).
        cache_max_views: views kept per process (least recently used dropped).
        noise_seed: seed of the stand-in detector's noise.
        wrong_fraction: fraction of each object's azimuth circle from which the stand-in detector
            predicts a confuser class (see ViewDependentNoise).
        far_m: views farther than this are wrong too (None: distance does not matter).
        random_wrong: probability that any other view is wrong too.
        miss_prob: probability that a visible object is missed.
        min_pixels_at_640: smallest visible object detected, in pixels at 640x480 (scaled to the
            image size).
        score_thresh: detection score threshold of a checkpoint detector (None: its own).
        noise_model: a fitted view-factor noise model (JSON, e.g.
            ``data_samples/detector/compact_viewdep_noise.json``): the stand-in then detects and
            misclassifies views by their distance, angle to the object's front, truncation and
            occlusion, as the detector it was fitted to does (None: the azimuth-sector noise above).
    """

    spec: str = "gt-noisy"
    cache: bool = True
    cache_xy_m: float = 0.1
    cache_yaw_deg: float = 10.0
    cache_max_views: int = 10000
    noise_seed: int = 0
    wrong_fraction: float = 0.3
    far_m: float | None = 4.0
    random_wrong: float = 0.1
    miss_prob: float = 0.05
    min_pixels_at_640: int = 400
    score_thresh: float | None = None
    noise_model: str | None = None


@dataclass(frozen=True)
class ExplorerConfig:
    """The macro-step engine: goals every ``goal_interval`` steps, ``episode_steps`` per episode.

    Attributes:
        goal_interval: the most steps spent on one long-term goal (paper: 20). A macro-step ends
            early when the goal is reached or unreachable (after at least one action).
        episode_steps: actions per episode (paper: 300).
        inflation_margin_m: the planner's extra clearance from obstacles (m).
        replan_every: the planner's distance field is recomputed on a fresh copy of the map every
            this many steps (and after every collision and new goal); 1 replans at every step.
            3 (our choice) makes planning 3x cheaper; the robot sees at least 0.75 m ahead of
            the two steps it may take on a slightly older map.
        map_score_threshold: detections scoring lower are not put into the robot's online map
            (issue 20): 0.5, the ``label`` step's default (``LabelConfig.map_score_threshold``),
            so the robot seeks the disagreement the labeller will use; a detector checkpoint
            outputs everything above 0.05. Runs recorded before this key used 0 (every detection).
        map: semantic voxel map settings (the label step's defaults).
        occupancy: explored/obstacle grid settings.
        reward: reward of a macro-step.
        observation: the policy's input.
        detector: detections while exploring.
    """

    goal_interval: int = 20
    episode_steps: int = 300
    inflation_margin_m: float = 0.08
    replan_every: int = 3
    map_score_threshold: float = 0.5
    map: MapConfig = field(default_factory=MapConfig)
    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    detector: DetectorConfig = field(default_factory=DetectorConfig)

    def __post_init__(self) -> None:
        if self.goal_interval < 1:
            raise InputError(f"explore.goal_interval must be at least 1, got {self.goal_interval}")
        if self.episode_steps < 1:
            raise InputError(f"explore.episode_steps must be at least 1, got {self.episode_steps}")
        if self.replan_every < 1:
            raise InputError(f"replan_every must be at least 1, got {self.replan_every}")
        if not 0 <= self.map_score_threshold <= 1:
            raise InputError(f"map_score_threshold must be in [0, 1], got {self.map_score_threshold}")
        ratio = self.observation.cell_m / self.occupancy.cell_m
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise InputError(f"observation cell {self.observation.cell_m} m must be a multiple of the occupancy cell "
                             f"{self.occupancy.cell_m} m")


@dataclass(frozen=True)
class SensorConfig:
    """The simulated camera used while exploring (training and evaluation).

    Attributes:
        width, height: image size (px). 128x96 (our choice: about 6x cheaper to render than
            320x240; the maps do not need more).
        noise: the scene style's sensor noise.
        seed: seed of the sensor noise and the start poses.
        color: render colour images; None (default): only when the detector needs them (a
            checkpoint does, the ``gt-noisy`` stand-in does not, and training then skips shading).
    """

    width: int = 128
    height: int = 96
    noise: bool = True
    seed: int = 0
    color: bool | None = None


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters (stable-baselines3 names).

    Attributes:
        learning_rate: Adam learning rate (paper: 2.5e-5).
        gamma: discount per macro-step (paper: 0.99).
        ent_coef: entropy coefficient (paper: 0.001).
        vf_coef: value-loss coefficient (paper: 0.5).
        n_steps: macro-steps collected per environment between updates (our choice).
        batch_size: minibatch size (our choice).
        n_epochs: passes over each rollout (our choice).
        gae_lambda: GAE lambda (SB3 default).
        clip_range: PPO clip (SB3 default).
        max_grad_norm: gradient clipping (SB3 default).
        log_std_init: initial log standard deviation of the goal distribution, in units of the
            window's half-width (our choice: -1, i.e. about 3.5 m at the default window).
        normalize_reward: divide rewards by a running estimate of the return's standard deviation
            (SB3 VecNormalize, observations untouched).
        heat_norm: standardise the goal map's logits over the window (our choice, the fix of the
            mean-goal collapse, see :mod:`.network`); False: the network of policies before it.
        log_beta_init: initial log temperature of the goal map (our choice: ln 4).
    """

    learning_rate: float = 2.5e-5
    gamma: float = 0.99
    ent_coef: float = 0.001
    vf_coef: float = 0.5
    n_steps: int = 64
    batch_size: int = 32
    n_epochs: int = 4
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    max_grad_norm: float = 0.5
    log_std_init: float = -1.0
    normalize_reward: bool = True
    heat_norm: bool = True
    log_beta_init: float = 1.3862943611198906


@dataclass(frozen=True)
class PPOTrainConfig:
    """A training run.

    Attributes:
        steps: environment steps (actions, as the paper counts them) to train for.
        envs: environments collecting experience.
        vec: ``dummy`` (all environments in this process) or ``subproc`` (one process each).
        checkpoint_every: environment steps between checkpoints.
        seed: seed of PPO, scene choice and start poses.
        threads: torch threads in the training process.
        ppo: PPO hyper-parameters.
        explorer: environment settings.
        sensor: simulated camera.
    """

    steps: int = 250_000
    envs: int = 1
    vec: str = "dummy"
    checkpoint_every: int = 5000
    seed: int = 0
    threads: int = 1
    ppo: PPOConfig = field(default_factory=PPOConfig)
    explorer: ExplorerConfig = field(default_factory=ExplorerConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise InputError(f"explore_train.steps must be at least 1, got {self.steps}")
        if self.envs < 1:
            raise InputError(f"explore_train.envs must be at least 1, got {self.envs}")
        if self.vec not in ("dummy", "subproc"):
            raise InputError(f"explore_train.vec must be dummy or subproc, got {self.vec!r}")
