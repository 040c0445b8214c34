"""Recording: write what a robot would log, plus ground truth (:class:`LogRecorder`).

The driving is the policy's: ``sim record`` (:func:`lookaround_cli.policy.record.record`) and
``explore run`` (:func:`lookaround_cli.policy.runner.run_online`) move the agent through the
:class:`~lookaround_cli.policy.explorer.Explorer` and hand every frame to a :class:`LogRecorder`.

Two outputs:

* ``ros2`` (default): a ROS 2 bag directory in MCAP storage with RealSense-like topics::

      /camera/color/image_raw                  sensor_msgs/Image rgb8
      /camera/color/image_raw/compressed       sensor_msgs/CompressedImage jpeg (with --compressed)
      /camera/aligned_depth_to_color/image_raw sensor_msgs/Image 16UC1 (mm, 0 = invalid)
      /camera/aligned_depth_to_color/image_raw/compressedDepth
                                               CompressedImage "16UC1; compressedDepth png" (with --compressed)
      /camera/color/camera_info                sensor_msgs/CameraInfo
      /tf                                      map -> odom -> base_link
      /tf_static                               base_link -> camera_link -> camera_color_optical_frame
      /odom                                    nav_msgs/Odometry (odom -> base_link)

  and, inside the bag directory, ``ground_truth.json``: COCO with ``images[].stamp_ns`` equal to
  the colour header stamps, task-class annotations (RLE masks, boxes, ``instance_id`` = the
  scene's instance id), and ``trajectory.png``, a top-down picture of the run.
* ``dataset``: the canonical dataset written directly (PNG colour), ground truth in
  ``annotations/ground_truth.json`` with image ids = frame indices.

``write_testset`` samples random navigable viewpoints with uniformly random headings instead.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from lookaround_cli import __version__
from lookaround_cli.core.robot import AgentState
from lookaround_cli.errors import InputError
from lookaround_cli.io.atomic import write_json_atomic
from lookaround_cli.io.coco import annotations_from_instances, make_coco, make_image
from lookaround_cli.io.dataset import DatasetWriter
from lookaround_cli.sim.agent import base_pose
from lookaround_cli.sim.scene import Scene
from lookaround_cli.sim.simulator import Observation, SimConfig, Simulator
from lookaround_cli.sim.topdown import draw_trajectory, render_topdown
from lookaround_cli.sim.view_factors import ViewFactorProbe

Progress = Callable[[int, int], None]

COLOR_TOPIC = "/camera/color/image_raw"
COMPRESSED_TOPIC = "/camera/color/image_raw/compressed"
DEPTH_TOPIC = "/camera/aligned_depth_to_color/image_raw"
COMPRESSED_DEPTH_TOPIC = "/camera/aligned_depth_to_color/image_raw/compressedDepth"
INFO_TOPIC = "/camera/color/camera_info"
ODOM_TOPIC = "/odom"
MAP_FRAME, ODOM_FRAME, BASE_FRAME = "map", "odom", "base_link"
LINK_FRAME, OPTICAL_FRAME = "camera_link", "camera_color_optical_frame"
FORMATS = ("ros2", "dataset")


@dataclass
class RecordConfig:
    """Recording options.

    Attributes:
        steps: number of actions (frames after the first observation).
        policy: goal picker name (``random-goals``, ``frontier``).
        goal_interval: steps between long-term goals (the paper: 20).
        fmt: ``ros2`` (MCAP bag) or ``dataset``.
        compressed: colour as JPEG and depth as PNG ``compressedDepth`` ``CompressedImage``
            messages instead of raw ``rgb8`` / ``16UC1`` images (about 10x smaller logs).
        jpeg_quality: JPEG quality for compressed colour.
        episode: episode name (default: the scene's style and seed).
        min_gt_area_px: smallest ground-truth mask kept (px); default: 100 px scaled from 640x480
            to the image size (the paper's threshold).
        start: start pose (x, y, yaw); default: random.
        overwrite: replace an existing output.
    """

    steps: int = 200
    policy: str = "frontier"
    goal_interval: int = 20
    fmt: str = "ros2"
    compressed: bool = False
    jpeg_quality: int = 90
    episode: str | None = None
    min_gt_area_px: int | None = None
    start: tuple[float, float, float] | None = None
    overwrite: bool = False


@dataclass
class RecordSummary:
    """What a recording produced."""

    out: Path
    frames: int
    annotations: int
    collisions: int
    path_length_m: float
    explored_m2: float
    goals: int
    per_class: dict[str, int] = field(default_factory=dict)


def min_area_for(width: int, height: int, at_640: int = 100) -> int:
    """The paper's 100 px at 640x480, scaled to another image size."""
    return max(1, int(round(at_640 * width * height / (640 * 480))))


def _prepare(out: Path, overwrite: bool) -> Path:
    from lookaround_cli.io.output_dir import prepare_output_dir

    prepare_output_dir(out, overwrite, ("sim-log", "dataset"))
    out.parent.mkdir(parents=True, exist_ok=True)
    # A hidden folder beside the target holds a bag directory of the final name (rosbag2 names
    # its storage file after the directory), which is renamed into place when complete.
    holder = out.parent / f".{out.name}.partial-{os.getpid()}"
    if holder.exists():
        shutil.rmtree(holder)
    holder.mkdir()
    return holder / out.name


def _finish(tmp: Path, out: Path) -> None:
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        os.replace(out, old)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True) if old.is_dir() else old.unlink()
    else:
        os.replace(tmp, out)
    if tmp.parent.name.startswith(f".{out.name}.partial-"):
        shutil.rmtree(tmp.parent, ignore_errors=True)


def _gt_images_info(scene: Scene, sim: Simulator, extra: dict) -> dict:
    return {"description": "lookaround simulator ground truth", "created_by": f"lookaround {__version__}",
            "scene": {k: scene.meta.get(k) for k in ("style", "seed", "generator", "source")},
            "intrinsics": sim.intrinsics.to_dict(), **extra}


class _Sink:
    """Where frames go: a ROS 2 bag or a dataset."""

    def __init__(self, fmt: str, path: Path, sim: Simulator, cfg: RecordConfig, episode: str, source: dict) -> None:
        self.fmt, self.sim, self.cfg, self.episode = fmt, sim, cfg, episode
        self.path = path
        if fmt == "ros2":
            from lookaround_cli.io.rosbag_writer import RosLogWriter

            self.bag = RosLogWriter(path, storage="mcap")
            self.static_written = False
        else:
            self.ds = DatasetWriter(path, overwrite=cfg.overwrite, rgb_format="png", source=source)
            self.ds.add_camera("camera", sim.intrinsics)
        self.file_names: list[str] = []

    def write(self, obs: Observation) -> None:
        assert obs.rgb is not None  # logs record colour: the recorder's simulator shades
        t = obs.stamp_ns
        if self.fmt == "ros2":
            b, sim = self.bag, self.sim
            if not self.static_written:
                b.write_tf(t, [(BASE_FRAME, LINK_FRAME, sim.T_base_link), (LINK_FRAME, OPTICAL_FRAME, sim.T_link_optical)], static=True)
                self.static_written = True
            b.write_tf(t, [(MAP_FRAME, ODOM_FRAME, np.eye(4)), (ODOM_FRAME, BASE_FRAME, obs.T_world_base)])
            b.write_odometry(ODOM_TOPIC, t, ODOM_FRAME, BASE_FRAME, obs.T_world_base)
            b.write_camera_info(INFO_TOPIC, t, OPTICAL_FRAME, sim.intrinsics)
            if self.cfg.compressed:
                b.write_compressed_color(COMPRESSED_TOPIC, t, OPTICAL_FRAME, obs.rgb, "jpeg", self.cfg.jpeg_quality)
            else:
                b.write_image(COLOR_TOPIC, t, OPTICAL_FRAME, obs.rgb, "rgb8")
            if self.cfg.compressed:
                from lookaround_cli.io.image_codecs import compressed_depth_format, encode_compressed_depth

                b.write_compressed_image(COMPRESSED_DEPTH_TOPIC, t, OPTICAL_FRAME,
                                         encode_compressed_depth(obs.depth, "16UC1", depth_max=65.0, png_level=6),
                                         compressed_depth_format("16UC1"))
            else:
                mm = np.rint(np.clip(obs.depth, 0, 65.535) * 1000.0).astype(np.uint16)
                b.write_image(DEPTH_TOPIC, t, OPTICAL_FRAME, mm, "16UC1")
            self.file_names.append("")
        else:
            rec = self.ds.add_frame(rgb=obs.rgb, depth_m=obs.depth, T_world_cam=obs.T_world_cam, stamp_ns=t,
                                    camera="camera", episode=self.episode)
            self.file_names.append(rec.rgb)

    def close(self, coco: dict, picture: np.ndarray | None) -> None:
        if self.fmt == "ros2":
            self.bag.close()
            write_json_atomic(self.path / "ground_truth.json", coco, indent=None)
            if picture is not None:
                cv2.imwrite(str(self.path / "trajectory.png"), cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
        else:
            self.ds.write_annotations("ground_truth", coco)
            if picture is not None:
                ok, buf = cv2.imencode(".png", cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
                (self.ds.tmp / "trajectory.png").write_bytes(buf.tobytes())
            self.ds.close()

    def abort(self) -> None:
        if self.fmt == "ros2":
            self.bag.abort()
        else:
            self.ds.abort()


class LogRecorder:
    """Writes a simulated run as a robot log with ground truth, frame by frame (``sim record`` and ``explore run``).

    The log appears at ``out`` only when :meth:`close` succeeds: a ROS 2 bag is written beside
    it and renamed into place, the dataset writer is atomic itself; :meth:`abort` leaves nothing.

    Args:
        scene: the scene (classes, ground-truth instances, top-down picture).
        sim: the simulator producing the frames (intrinsics and camera mount).
        out: output bag directory (``ros2``) or dataset folder (``dataset``).
        config: recording options (``fmt``, ``compressed``, ``jpeg_quality``, ``min_gt_area_px``,
            ``overwrite``).
        episode: episode name.
        source: the log's source description (``dataset.json``).

    Raises:
        OutputExistsError: if ``out`` exists without ``config.overwrite``.
    """

    def __init__(self, scene: Scene, sim: Simulator, out: Path, config: RecordConfig, episode: str, source: dict) -> None:
        self.scene, self.sim, self.out, self.config, self.episode = scene, sim, Path(out), config, episode
        self.target = _prepare(self.out, config.overwrite) if config.fmt == "ros2" else self.out
        self.sink = _Sink(config.fmt, self.target, sim, config, episode, source)
        self.lut = scene.instance_class_lut()
        w, h = sim.config.width, sim.config.height
        self.min_area = config.min_gt_area_px if config.min_gt_area_px is not None else min_area_for(w, h)
        self.probe = ViewFactorProbe(scene)  # per-annotation viewing conditions (annotations[].view)
        self.images: list[dict] = []
        self.anns: list[dict] = []
        self.trajectory: list[np.ndarray] = []
        self.yaws: list[float] = []

    def add(self, obs: Observation, state: AgentState) -> None:
        """Write one frame and its ground truth; ``state`` is the robot's pose at it."""
        k = len(self.images)
        self.sink.write(obs)
        self.images.append(make_image(k, self.sim.config.width, self.sim.config.height, "", stamp_ns=int(obs.stamp_ns),
                                      step=int(obs.step)))
        new = annotations_from_instances(obs.instance, self.lut, k, len(self.anns) + 1, self.min_area)
        self.anns += self.probe.annotate(new, obs.instance, obs.depth_clean, obs.T_world_cam, self.sim.intrinsics)
        self.trajectory.append(state.xy)
        self.yaws.append(state.yaw)

    def close(self, policy: str, goals: list[np.ndarray]) -> None:
        """Write the ground truth and ``trajectory.png`` (``goals``: (2,) points drawn on it) and put the log in place."""
        cfg = self.config
        if cfg.fmt == "dataset":
            for im, name in zip(self.images, self.sink.file_names):
                im["file_name"] = name
        coco = make_coco(self.images, self.anns, self.scene.classes,
                         _gt_images_info(self.scene, self.sim, {"policy": policy, "episode": self.episode, "format": cfg.fmt}))
        pic = draw_trajectory(render_topdown(self.scene, labels=True), np.array(self.trajectory), np.array(self.yaws),
                              goals=np.array(goals) if len(goals) else None)
        self.sink.close(coco, pic)
        if cfg.fmt == "ros2":
            _finish(self.target, self.out)

    def abort(self) -> None:
        """Drop the partial log."""
        self.sink.abort()
        if self.config.fmt == "ros2":
            shutil.rmtree(self.target.parent, ignore_errors=True)

    def per_class(self) -> dict[str, int]:
        """Ground-truth masks per task class."""
        return per_class_counts(self.scene.classes, self.anns)


def per_class_counts(classes: list[str] | tuple[str, ...], anns: list[dict]) -> dict[str, int]:
    """Annotations per class name (``category_id`` k is ``classes[k - 1]``)."""
    out = {c: 0 for c in classes}
    for a in anns:
        out[classes[a["category_id"] - 1]] += 1
    return out


def sample_viewpoints(scene: Scene, sim: Simulator, n: int, rng: np.random.Generator, min_objects: int = 1,
                      min_area_px: int = 25, tries: int = 30) -> list[tuple[AgentState, Observation]]:
    """Random navigable viewpoints with uniformly random headings (not all facing one way).

    Each viewpoint shows at least ``min_objects`` task-class instances of ``min_area_px`` or more
    when possible within ``tries`` attempts (otherwise the last attempt is kept).
    """
    lut = scene.instance_class_lut()
    out = []
    for k in range(n):
        best = None
        for _ in range(tries):
            state = sim.agent.random_state()
            T = base_pose(state, scene.floor_z) @ sim.T_base_cam
            obs = sim.render_at(T, sim.stamp_ns(k), k, base_pose(state, scene.floor_z))
            ids, counts = np.unique(obs.instance, return_counts=True)
            seen = sum(1 for i, c in zip(ids, counts) if 0 < i < len(lut) and lut[i] > 0 and c >= min_area_px)
            best = (state, obs)
            if seen >= min_objects:
                break
        assert best is not None
        out.append(best)
    return out


def write_testset(scene: Scene, out: Path | str, n: int, sim_config: SimConfig | None = None, min_objects: int = 1,
                  overwrite: bool = False, progress: Progress | None = None) -> RecordSummary:
    """Write a dataset of ``n`` random viewpoints with ground truth (for evaluation).

    Raises:
        InputError: if ``n`` < 1.
    """
    if n < 1:
        raise InputError(f"`n` must be at least 1, got {n}")
    scfg = sim_config or SimConfig()
    sim = Simulator(scene, scfg)
    rng = np.random.default_rng([scfg.seed, 3])
    min_area = min_area_for(scfg.width, scfg.height)
    out = Path(out)
    from lookaround_cli.io.output_dir import prepare_output_dir

    prepare_output_dir(out, overwrite, ("dataset",))
    lut = scene.instance_class_lut()
    episode = f"testset-{scene.meta.get('style', 'scene')}-{scene.meta.get('seed', 0)}"
    probe = ViewFactorProbe(scene)
    images: list[dict] = []
    anns: list[dict] = []
    source = {"simulator": f"lookaround {__version__}", "scene": dict(scene.meta), "kind": "testset",
              "noise": scfg.noise, "pose_source": "simulator ground truth"}
    with DatasetWriter(out, overwrite=overwrite, rgb_format="png", source=source) as ds:
        ds.add_camera("camera", sim.intrinsics)
        for k in range(n):
            (state, obs), = sample_viewpoints(scene, sim, 1, rng, min_objects, min_area)
            rec = ds.add_frame(rgb=obs.rgb, depth_m=obs.depth, T_world_cam=obs.T_world_cam, stamp_ns=sim.stamp_ns(k),
                               camera="camera", episode=episode)
            images.append(make_image(k, scfg.width, scfg.height, rec.rgb, stamp_ns=int(rec.stamp_ns)))
            anns += probe.annotate(annotations_from_instances(obs.instance, lut, k, len(anns) + 1, min_area),
                                   obs.instance, obs.depth_clean, obs.T_world_cam, sim.intrinsics)
            if progress is not None:
                progress(k + 1, n)
        ds.write_annotations("ground_truth", make_coco(images, anns, scene.classes, _gt_images_info(scene, sim, {"kind": "testset"})))
    return RecordSummary(out, n, len(anns), 0, 0.0, 0.0, 0, per_class_counts(scene.classes, anns))


# Public name of the ground-truth header (photo views write their own datasets).
ground_truth_info = _gt_images_info
