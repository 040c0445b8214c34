"""A small synthetic dataset with ground truth, for tests, demos and benchmarks (no simulator needed).

Each episode is a :class:`lookaround_cli.mapping.noise.BoxScene` (boxes of the task classes on a
floor, in the episode's own world frame) seen by a camera that circles it at a height of
1.2-1.6 m, looking at the scene's centre. Frames are ray-cast (exact depth and instance masks);
colour is the class colour shaded by depth. The ground truth ``annotations/ground_truth.json`` has
one annotation per visible object per frame with ``instance_id`` unique in the dataset.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.dataset import DatasetWriter
from lookaround_cli.mapping.noise import BoxScene, look_at
from lookaround_cli.viz.colors import class_colors

#: The default scene: (lo, hi, class) of each box (m, class 1..6), arranged so that from some
#: directions the tv (class 5) on the floor is hidden behind the couch (class 1).
DEFAULT_BOXES: tuple[tuple[tuple[float, float, float], tuple[float, float, float], int], ...] = (
    ((-0.2, -0.4, 0.0), (0.7, 0.4, 0.8), 1),    # couch
    ((1.3, -0.3, 0.0), (1.7, 0.1, 0.45), 5),    # tv, behind the couch seen from -x
    ((-1.5, 0.8, 0.0), (-1.0, 1.3, 1.1), 2),    # potted plant
    ((0.6, 1.2, 0.0), (1.6, 1.8, 0.5), 3),      # bed
    ((-1.4, -1.6, 0.0), (-0.9, -1.1, 0.7), 4),  # toilet
    ((0.5, -1.8, 0.0), (1.4, -1.1, 0.75), 6),   # dining table
)


@dataclass
class SyntheticEpisode:
    """One episode: its scene, poses and the dataset-wide id of its box 0."""

    name: str
    scene: BoxScene
    poses: list[np.ndarray]
    id_offset: int


def default_scene(jitter: float = 0.0, seed: int = 0) -> BoxScene:
    """:data:`DEFAULT_BOXES`, each moved by up to ``jitter`` m in x and y (seeded)."""
    rng = np.random.default_rng(seed)
    lo = np.array([b[0] for b in DEFAULT_BOXES], np.float64)
    hi = np.array([b[1] for b in DEFAULT_BOXES], np.float64)
    shift = np.zeros_like(lo)
    if jitter:
        shift[:, :2] = rng.uniform(-jitter, jitter, size=(lo.shape[0], 2))
    return BoxScene(lo + shift, hi + shift, np.array([b[2] for b in DEFAULT_BOXES]), floor_z=0.0)


def orbit_poses(n: int, radius: float = 3.6, centre: tuple[float, float] = (0.1, 0.0), seed: int = 0,
                start: float = 0.0) -> list[np.ndarray]:
    """``n`` camera poses on a circle around ``centre``, looking at it, heights 1.2-1.6 m."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        a = start + 2 * np.pi * k / n
        h = 1.4 + 0.2 * np.sin(3 * a) + rng.uniform(-0.02, 0.02)
        r = radius * (1 + 0.08 * np.cos(2 * a))
        eye = np.array([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a), h])
        out.append(look_at(eye, [centre[0], centre[1], 0.45]))
    return out


def shade(instance: np.ndarray, depth: np.ndarray, classes: np.ndarray, seed: int = 0) -> np.ndarray:
    """(H, W, 3) uint8 colour: class colour by instance (floor beige), darker with depth, light noise."""
    inst_cls = np.asarray(classes)[instance]
    rgb = class_colors(inst_cls).astype(np.float32)
    rgb[instance == 0] = (205, 190, 160)
    rgb[depth <= 0] = (40, 40, 40)
    f = np.clip(1.15 - 0.08 * depth, 0.45, 1.0)[..., None]
    rng = np.random.default_rng(seed)
    return np.clip(rgb * f + rng.normal(0, 3, rgb.shape), 0, 255).astype(np.uint8)


def write_box_dataset(root: Path | str, episodes: int = 1, frames: int = 24, width: int = 320, height: int = 240,
                      hfov_deg: float = 70.0, jitter: float = 0.1, seed: int = 0, overwrite: bool = False,
                      scenes: list[BoxScene] | None = None,
                      classes: tuple[str, ...] = DEFAULT_TASK_CLASSES) -> list[SyntheticEpisode]:
    """Write the synthetic dataset (and its ground truth).

    Args:
        root: the dataset folder.
        episodes: number of episodes (scenes, each in its own world frame).
        frames: frames per episode.
        width, height: image size (px).
        hfov_deg: horizontal field of view (deg).
        jitter: random box displacement per episode (m).
        seed: seed of the layouts and poses.
        overwrite: replace an existing dataset.
        scenes: explicit scenes (one per episode) instead of the default one.
        classes: the ground truth's class names (box class ``k`` is ``classes[k - 1]``).

    Returns:
        The episodes (scene, poses, instance id offset: box ``b`` of an episode has the
        dataset-wide instance id ``id_offset + b + 1``).
    """
    intr = Intrinsics.from_hfov(np.deg2rad(hfov_deg), width, height)
    eps: list[SyntheticEpisode] = []
    images: list[dict] = []
    anns: list[dict] = []
    offset = 0
    with DatasetWriter(root, overwrite=overwrite, rgb_format="png", source={"kind": "synthetic box scenes", "seed": seed}) as w:
        cam = w.add_camera("cam", intr)
        for e in range(episodes):
            scene = scenes[e] if scenes is not None else default_scene(jitter if e else 0.0, seed + e)
            poses = orbit_poses(frames, seed=seed + 100 + e, start=0.3 * e)
            ep = SyntheticEpisode(f"episode_{e}", scene, poses, offset)
            eps.append(ep)
            cls_of = {offset + b + 1: int(c) for b, c in enumerate(scene.classes)}
            for k, T in enumerate(poses):
                depth, inst = scene.render(intr, T)
                rgb = shade(inst, depth, scene.instance_classes, seed + k)
                rec = w.add_frame(rgb=rgb, depth_m=depth, T_world_cam=T, stamp_ns=(e * 10**6 + k) * 10**8, camera=cam,
                                  episode=ep.name)
                image_id = rec.index + 1
                images.append(coco_io.make_image(image_id, width, height, rec.rgb, frame_id=rec.id))
                gid = np.where(inst > 0, inst + offset, 0)
                anns.extend(coco_io.annotations_from_instances(gid, cls_of, image_id, len(anns) + 1, min_area_px=1))
            offset += len(scene.classes)
        w.write_annotations("ground_truth", coco_io.make_coco(images, anns, classes, info={"description": "synthetic box scenes"}))
    return eps
