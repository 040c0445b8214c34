"""Config keys and the command-line flags that set them.

Library code names config keys in its errors (``explore.goal_interval must be at least 1``), and the
arguments of its functions in backticks (``pass `overwrite=True` ``), since a library user never
typed a flag. The CLI's error handler (:func:`lookaround_cli.cli.app.main`) turns
each key of the running command's table into its flag (``--goal-interval must be at least 1``), so a
user of the CLI reads the option they can change.

A key is ``SECTION.FIELD`` (nested fields dotted too: ``explore_train.ppo.learning_rate``), where
:data:`SECTIONS` names the config dataclass of each section. The same tables say which options
mirror a config field: ``tests/test_cli_config_drift.py`` checks that every such field exists and
that the option's default (or the default its help text states) is the field's.
"""

from __future__ import annotations

import importlib
import re
from functools import lru_cache
from typing import Any

#: section -> ``module:Class`` of its config dataclass.
SECTIONS: dict[str, str] = {
    "finetune": "lookaround_cli.detection.engine:TrainConfig",
    "label": "lookaround_cli.labeling.config:LabelConfig",
    "explore": "lookaround_cli.policy.config:ExplorerConfig",
    "explore_train": "lookaround_cli.policy.config:PPOTrainConfig",
    "ingest": "lookaround_cli.io.log_ingest:LogIngestConfig",
    "topics": "lookaround_cli.io.topic_select:TopicOverrides",
    "folder": "lookaround_cli.io.folder:FolderOptions",
    "record": "lookaround_cli.sim.recorder:RecordConfig",
    "inference": "lookaround_cli.detection.config:InferenceConfig",
    "mesh": "lookaround_cli.sim.user_mesh:UserMeshOptions",
    "sim": "lookaround_cli.sim.simulator:SimConfig",
    "photos": "lookaround_cli.sim.photo_views:PhotoViewConfig",
    "agreement": "lookaround_cli.evaluation.view_agreement:AgreementConfig",
    "table1": "lookaround_cli.bench.config:Table1Config",
}

_SIM = {"sim.seed": "--seed", "sim.noise": "--no-noise", "sim.width": "--width", "sim.height": "--height"}
_CAMERA = {"sim.hfov_deg": "--hfov", "sim.camera_height_m": "--camera-height", "sim.camera_pitch_deg": "--pitch"}

_EXPLORER = {"explore.goal_interval": "--goal-interval", "explore.replan_every": "--replan-every"}
_INFERENCE = {"inference.device": "--device", "inference.precision": "--precision"}

#: command (``"finetune"``, ``"explore train"``) -> {config key: flag}. A flag that switches a
#: default ``True`` field off (``--no-soft`` for ``finetune.use_soft``) is listed as such.
FLAGS: dict[str, dict[str, str]] = {
    "finetune": {
        **{f"finetune.{k}": f"--{k.replace('_', '-')}" for k in (
            "epochs", "batch_size", "micro_batch", "optimizer", "lr", "momentum", "weight_decay", "schedule",
            "warmup_steps", "grad_clip", "triplet_weight", "ignore_iof", "skip_unlabelled", "seed", "workers",
            "device", "precision", "threads", "select", "val_max_images", "max_steps")},
        "finetune.soft_alpha": "--alpha", "finetune.triplet_margin": "--margin", "finetune.distill_weight": "--distill",
        "finetune.use_soft": "--no-soft", "finetune.use_triplet": "--no-triplet", "finetune.enabled": "--no-augment",
        "finetune.group_views": "--no-group-views", "finetune.freeze_bn": "--train-bn",
        "inference.device": "--device",  # finetune resolves its device as detect does
    },
    "label": {
        "label.method": "--method", "label.classes": "--classes", "label.artefacts": "--no-artefacts",
        "label.merge_codetected": "--merge-codetected", "label.min_view_support": "--min-view-support",
        "label.min_label_score": "--min-label-score", "label.ignore_score_threshold": "--ignore-from",
    },
    "detect": {"inference.batch_size": "--batch-size", "inference.score_thresh": "--score-thresh",
               "inference.threads": "--threads", **_INFERENCE},
    "eval": {"inference.batch_size": "--batch-size", **_INFERENCE},
    "explore run": {**_EXPLORER, "explore.detector.spec": "--detector"},
    "explore eval": {**_EXPLORER, "explore.detector.spec": "--detector"},
    "explore replay": {"explore.goal_interval": "--goal-interval"},
    "explore train": {
        **_EXPLORER, "explore.episode_steps": "--episode-steps", "explore.detector.spec": "--detector",
        **{f"explore_train.{k}": f"--{k.replace('_', '-')}" for k in ("steps", "envs", "vec", "checkpoint_every", "seed", "threads")},
        "explore_train.ppo.learning_rate": "--lr", "explore_train.ppo.gamma": "--gamma",
        "explore_train.ppo.ent_coef": "--ent-coef", "explore_train.ppo.vf_coef": "--vf-coef",
        "explore_train.ppo.n_steps": "--n-steps", "explore_train.ppo.batch_size": "--batch-size",
        "explore_train.ppo.n_epochs": "--epochs", "explore_train.ppo.normalize_reward": "--no-reward-norm",
        "explore_train.explorer.goal_interval": "--goal-interval", "explore_train.explorer.episode_steps": "--episode-steps",
        "explore_train.explorer.replan_every": "--replan-every", "explore_train.explorer.reward.kind": "--reward",
        "explore_train.explorer.detector.spec": "--detector", "explore_train.explorer.detector.cache": "--no-cache",
        "explore_train.sensor.width": "--width", "explore_train.sensor.height": "--height",
    },
    "ingest": {
        **{f"ingest.{k}": f"--{k.replace('_', '-')}" for k in (
            "stride", "max_frames", "episode", "fixed_frame", "camera_frame", "pose_frame", "rgb_format",
            "depth_png_level", "workers")},
        # the CLI builds the intrinsics from a file or from four numbers
        "ingest.intrinsics": "--intrinsics FILE or --fx/--fy/--cx/--cy",
        "ingest.sync_tolerance_ms": "--sync-tolerance", "ingest.start_s": "--start", "ingest.end_s": "--end",
        "ingest.tf_max_gap_s": "--tf-max-gap", "ingest.undistort": "--no-undistort",
        "ingest.static_tf_topics": "--static-tf-topic",
        "topics.rgb": "--rgb-topic", "topics.depth": "--depth-topic", "topics.info": "--info-topic",
        "topics.pose_source": "--pose-source",
        **{f"folder.{k}": f"--{k.replace('_', '-')}" for k in (
            "rgb_dir", "depth_dir", "pose_file", "pose_format", "pose_convention", "invert_poses", "depth_scale",
            "depth_encoding", "association", "frame_rate", "fx", "fy", "cx", "cy")},
        "folder.intrinsics_file": "--intrinsics",
    },
    "sim import": {"mesh.up_axis": "--up-axis", "mesh.floor_z": "--floor-z", "mesh.scale": "--scale",
                   "mesh.label_property": "--label-property", "mesh.style": "--style", "mesh.labels": "--labels",
                   "mesh.classes": "--classes"},
    "sim record": {"record.steps": "--steps", "record.fmt": "--format", "record.policy": "--policy",
                   "record.goal_interval": "--goal-interval", "record.compressed": "--compressed",
                   "record.jpeg_quality": "--jpeg-quality", **_SIM, **_CAMERA, "sim.shadows": "--shadows"},
    "sim testset": {**_SIM, **_CAMERA},
    "sim photos": {"sim.seed": "--seed", "sim.noise": "--no-noise", "sim.width": "--width", "sim.height": "--height",
                   "photos.eye_height_m": "--eye-height", "photos.hfov_deg": "--hfov",
                   "photos.max_front_angle_deg": "--max-angle", "photos.fill": "--fill", "photos.min_visible": "--min-visible"},
    "sim render": dict(_SIM),
    "bench consistency": {"agreement.iou": "--iou", "agreement.match": "--match",
                          "agreement.score_threshold": "--score-threshold", "agreement.min_views": "--min-views"},
    "bench table1": {"table1.steps_per_scene": "--steps", "table1.test_views": "--test-views", "table1.jobs": "--jobs",
                     "table1.detector": "--detector"},
}
# `explore run` records through the same recorder (its --steps is the episode length)
FLAGS["explore run"].update({"explore.episode_steps": "--steps", "record.fmt": "--format", "record.compressed": "--compressed"})


#: Arguments of library functions that are no config field (the output, whether to replace it...):
#: messages name them in backticks, as Python code would (`` `out` ``, `` `overwrite=True` ``).
#: ``"*"``: every command.
ARGUMENTS: dict[str, dict[str, str]] = {
    "*": {"`out`": "--out", "`overwrite=True`": "--overwrite", "`resume=True`": "--resume"},
    "finetune": {"`init_weights`": "--weights", "`weights`": "--weights", "`model_config`": "--arch", "`arch`": "--arch",
                 "`validation`": "--val DATASET[:LABELS]"},
    "detect": {"`weights`": "--weights", "`arch`": "--arch", "`class_names`": "--class-names", "`name`": "--detector name"},
    "eval": {"`weights`": "--weights", "`arch`": "--arch", "`name`": "--detector name", "`source`": "--detections"},
    "label": {"`source`": "--detections", "`rerun=True`": "--rerun", "`export_dir`": "--export-dir"},
    "ingest": {"`fmt`": "--format", "`undistort=False`": "--no-undistort", "`width`": "--width", "`height`": "--height"},
    "info": {"`fmt`": "--format"},
    "bench consistency": {"`source`": "--detections"},
    "explore train": {"`scenes`": "--scenes"},
    "explore run": {"`policy`": "--policy"},
    "explore eval": {"`policy`": "--policy", "`scenes`": "--scenes"},
    "explore replay": {"`policy`": "--policy", "`detections`": "--detections"},
    "sim testset": {"`n`": "--n"},
    "sim photos": {"`n`": "--n"},
    "sim render": {"`n`": "--n"},
}


def config_class(section: str) -> Any:
    """The config dataclass of ``section`` (a key of :data:`SECTIONS`), imported on first use."""
    module, name = SECTIONS[section].split(":")
    return getattr(importlib.import_module(module), name)


def command_of(argv: list[str]) -> str:
    """The command an argument list runs: ``"label"``, ``"explore train"`` (root options skipped)."""
    words = [a for a in argv if not a.startswith("-")][:2]
    if len(words) == 2 and (" ".join(words) in FLAGS or " ".join(words) in ARGUMENTS):
        return " ".join(words)
    return words[0] if words else ""


def table(command: str) -> dict[str, str]:
    """Every key -> flag of ``command``: its config keys, its arguments and those of every command."""
    return {**ARGUMENTS["*"], **ARGUMENTS.get(command, {}), **FLAGS.get(command, {})}


@lru_cache(maxsize=None)
def _pattern(command: str) -> re.Pattern[str]:
    keys = sorted(table(command), key=len, reverse=True)  # longest first: a key may start another
    return re.compile(r"(?<![\w.`])(" + "|".join(re.escape(k) for k in keys) + r")(?!\w|\.\w)")


def to_flags(message: str, command: str) -> str:
    """``message`` with each config key of ``command``'s table replaced by its flag.

    Args:
        message: a library error message (names keys such as ``label.min_view_support``).
        command: the running command, as :func:`command_of` gives it.

    Returns:
        The message a CLI user reads (``--min-view-support``); unchanged for keys the command has no
        flag for.
    """
    flags = table(command)
    return _pattern(command).sub(lambda m: flags[m.group(1)], message)


__all__ = ["ARGUMENTS", "FLAGS", "SECTIONS", "command_of", "config_class", "table", "to_flags"]
