"""Automatic choice of the colour, depth, camera-info and pose sources of a log.

Choice is by message kind and encoding first, then by name: RealSense (``/camera/color/image_raw``,
``/camera/aligned_depth_to_color/image_raw``), Azure Kinect (``/rgb/image_raw``,
``/depth_to_rgb/image_raw``), ZED (``/zed/zed_node/rgb/image_rect_color``,
``/zed/zed_node/depth/depth_registered``), Orbbec (``/camera/color/image_raw``,
``/camera/depth/image_raw`` with depth registration) and simulators (``/rgb``, ``/depth``) all score
well. When two candidates tie, the choice is refused with a message listing them and the option
that picks one.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from lookaround_cli.errors import InputError
from lookaround_cli.io.messages import (
    KIND_CAMERA_INFO, KIND_COMPRESSED, KIND_IMAGE, KIND_ODOMETRY, KIND_POSE, KIND_TF, KIND_TF_STATIC, TopicInfo,
)

_DEPTH_ENCODINGS = {"16uc1", "mono16", "32fc1", "16sc1"}
_COLOR_ENCODINGS = {"rgb8", "bgr8", "rgba8", "bgra8", "mono8", "rgb16", "bgr16", "rgba16", "bgra16", "yuv422", "uyvy", "yuyv",
                    "bayer_rggb8", "bayer_bggr8", "bayer_gbrg8", "bayer_grbg8", "8uc3", "8uc4", "nv12", "nv21"}

# (pattern, score) applied to the lower-cased topic name; the highest sum wins.
_COLOR_HINTS = [
    (r"colou?r", 4), (r"\brgb\b|/rgb", 4), (r"image_rect_color", 3), (r"image_raw", 1), (r"/left/", 1),
    (r"depth|disparity|infra|/ir/|/ir\b|confidence|thermal|mask|segment|semantic|label|instance|right", -10),
    (r"/compressed$", -1), (r"/theora", -10),
]
_DEPTH_HINTS = [
    (r"aligned_depth_to_colou?r|depth_to_rgb|depth_registered|registered", 6), (r"depth", 3),
    (r"image_rect_raw|image_raw", 1), (r"/compresseddepth$", -1), (r"confidence|disparity|infra|colou?r(?!_)", -10),
]
_POSE_HINTS = [(r"odom", 2), (r"pose", 2), (r"ground_?truth|gt|vicon|mocap|slam|orb|vins", 3), (r"filtered", 1)]


@dataclass
class TopicChoice:
    """The topics/pose source an ingest uses, and why.

    Attributes:
        rgb, depth: image topics.
        info: camera-info topic for the colour camera (None: intrinsics from the user).
        pose_source: ``"tf"`` or the name of an Odometry / PoseStamped topic.
        tf_topics: the TF topics read (``/tf``, ``/tf_static`` ...).
        notes: human-readable reasons for each choice (shown by ``info`` and in the summary).
    """

    rgb: str
    depth: str
    info: str | None
    pose_source: str
    tf_topics: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


@dataclass
class TopicOverrides:
    """User overrides (CLI options or a topic-map file; CLI wins).

    Attributes:
        rgb: colour image topic (None: chosen from the log).
        depth: depth image topic, registered to colour (None: chosen from the log).
        info: camera info topic of the colour camera (None: chosen from the log).
        pose_source: ``"tf"`` or an Odometry / PoseStamped topic (None: chosen from the log).
    """

    rgb: str | None = None
    depth: str | None = None
    info: str | None = None
    pose_source: str | None = None

    @staticmethod
    def from_file(path: Path | str) -> "TopicOverrides":
        """Read a topic map: JSON or YAML-like ``key: value`` lines with keys rgb/depth/info/pose_source."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as e:
            raise InputError(f"{path}: cannot read topic map ({e.strerror})") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError:
            data = {}
            for ln, line in enumerate(text.splitlines(), 1):
                line = line.split("#", 1)[0].strip()
                if not line:
                    continue
                if ":" not in line:
                    raise InputError(f"{path}:{ln}: expected 'key: value' (keys: rgb, depth, info, pose_source)") from None
                k, v = line.split(":", 1)
                data[k.strip()] = v.strip().strip("'\"")
        aliases = {"rgb_topic": "rgb", "color": "rgb", "colour": "rgb", "depth_topic": "depth", "info_topic": "info",
                   "camera_info": "info", "pose": "pose_source", "pose_topic": "pose_source"}
        out = TopicOverrides()
        for k, v in data.items():
            key = aliases.get(k, k)
            if key not in ("rgb", "depth", "info", "pose_source"):
                raise InputError(f"{path}: unknown key {k!r} (use rgb, depth, info, pose_source)")
            setattr(out, key, str(v))
        return out

    def merged(self, other: "TopicOverrides") -> "TopicOverrides":
        """Self's values where set, else ``other``'s."""
        return TopicOverrides(*(getattr(self, f) or getattr(other, f) for f in ("rgb", "depth", "info", "pose_source")))


def _score(name: str, hints: list[tuple[str, int]]) -> int:
    n = name.lower()
    return sum(s for pat, s in hints if re.search(pat, n))


def _enc(t: TopicInfo) -> str:
    return (t.encoding or "").lower()


def is_depth_topic(t: TopicInfo) -> bool:
    """Depth by encoding (16UC1 / 32FC1 / compressedDepth), else by name when the encoding is unknown."""
    e = _enc(t)
    if t.kind == KIND_COMPRESSED:
        return "compresseddepth" in e or "compresseddepth" in t.name.lower() or (
            "depth" in t.name.lower() and "png" in e and "bgr" not in e and "rgb" not in e)
    if t.kind != KIND_IMAGE:
        return False
    if e:
        return e in _DEPTH_ENCODINGS
    return "depth" in t.name.lower()


def is_color_topic(t: TopicInfo) -> bool:
    """Colour by encoding/format (rgb8, bgr8, jpeg ...), never a depth topic."""
    if t.kind not in (KIND_IMAGE, KIND_COMPRESSED) or is_depth_topic(t):
        return False
    e = _enc(t)
    if t.kind == KIND_IMAGE and e and e not in _COLOR_ENCODINGS:
        return False
    return True


def _namespace(topic: str) -> str:
    parts = topic.rstrip("/").split("/")
    # /camera/color/image_raw/compressed -> /camera/color
    while parts and parts[-1] in ("compressed", "compressedDepth", "image_raw", "image_rect_raw", "image_rect_color",
                                   "image_rect", "image", "image_color", "depth_registered"):
        parts.pop()
    return "/".join(parts)


def _pick(cands: list[TopicInfo], score, what: str, option: str) -> TopicInfo:
    scored = sorted(((score(t), t.count, t.name, t) for t in cands), key=lambda x: (-x[0], -x[1], x[2]))
    if len(scored) > 1 and scored[0][0] == scored[1][0] and scored[0][1] == scored[1][1]:
        names = ", ".join(s[2] for s in scored if s[0] == scored[0][0])
        raise InputError(f"several {what} topics fit equally well ({names}); choose one with {option}")
    return scored[0][3]


def choose_topics(topics: list[TopicInfo], overrides: TopicOverrides | None = None, source: str = "log") -> TopicChoice:
    """Choose the colour, depth, camera-info and pose sources.

    Args:
        topics: the log's topics (with peeked encodings where available).
        overrides: user choices; each must name an existing topic.
        source: the log's name for messages.

    Returns:
        The choice, with notes explaining it.

    Raises:
        InputError: no image topics, no depth, an ambiguous choice, or an override naming a
            topic that does not exist.
    """
    ov = overrides or TopicOverrides()
    by_name = {t.name: t for t in topics}
    notes: list[str] = []

    def need(name: str, option: str) -> TopicInfo:
        if name not in by_name:
            near = [t.name for t in topics if t.kind in (KIND_IMAGE, KIND_COMPRESSED, KIND_CAMERA_INFO, KIND_ODOMETRY, KIND_POSE)]
            raise InputError(f"{source}: {option} {name!r} is not a topic of this log (image/info/pose topics: {', '.join(near) or 'none'})")
        return by_name[name]

    images = [t for t in topics if t.kind in (KIND_IMAGE, KIND_COMPRESSED) and t.count > 0]
    if not images and not (ov.rgb and ov.depth):
        raise InputError(f"{source}: no image topics (sensor_msgs/Image, CompressedImage or Foxglove images); run `lookaround info {source}` to list its topics")

    # Colour
    if ov.rgb:
        rgb = need(ov.rgb, "topics.rgb")
        notes.append(f"colour {rgb.name}: chosen by the user")
    else:
        colour = [t for t in images if is_color_topic(t)]
        if not colour:
            raise InputError(f"{source}: no colour image topic (found only: {', '.join(t.name + ' [' + (t.encoding or '?') + ']' for t in images)}); pass topics.rgb")
        # Prefer raw over a compressed copy of the same stream.
        rgb = _pick(colour, lambda t: _score(t.name, _COLOR_HINTS) + (1 if t.kind == KIND_IMAGE else 0), "colour", "topics.rgb")
        notes.append(f"colour {rgb.name}: {rgb.msgtype} {rgb.encoding or ''}".rstrip())

    # Depth: registered to colour (same size) preferred.
    if ov.depth:
        depth = need(ov.depth, "topics.depth")
        notes.append(f"depth {depth.name}: chosen by the user")
    else:
        dcands = [t for t in images if is_depth_topic(t) and t.name != rgb.name]
        if not dcands:
            raise InputError(f"{source}: no depth image topic (16UC1, 32FC1 or compressedDepth); pass topics.depth if depth is published under another encoding")

        def dscore(t: TopicInfo) -> int:
            s = _score(t.name, _DEPTH_HINTS) + (1 if t.kind == KIND_IMAGE else 0)
            if rgb.width and t.width:
                s += 3 if (t.width, t.height) == (rgb.width, rgb.height) else -3
            if _namespace(t.name).rsplit("/", 1)[0] == _namespace(rgb.name).rsplit("/", 1)[0]:
                s += 1
            return s

        depth = _pick(dcands, dscore, "depth", "topics.depth")
        notes.append(f"depth {depth.name}: {depth.msgtype} {depth.encoding or ''}".rstrip())

    # Camera info: the one in the colour topic's namespace.
    infos = [t for t in topics if t.kind == KIND_CAMERA_INFO and t.count > 0]
    info: TopicInfo | None
    if ov.info:
        info = need(ov.info, "topics.info")
        notes.append(f"camera info {info.name}: chosen by the user")
    elif infos:
        ns = _namespace(rgb.name)

        def iscore(t: TopicInfo) -> int:
            tns = _namespace(t.name.rsplit("/", 1)[0]) if t.name.endswith(("camera_info", "calibration")) else _namespace(t.name)
            s = 0
            if tns == ns:
                s += 10
            elif ns.startswith(tns) or tns.startswith(ns):
                s += 4
            if rgb.frame_id and t.frame_id and t.frame_id.lstrip("/") == rgb.frame_id.lstrip("/"):
                s += 5
            if rgb.width and t.width and (t.width, t.height) == (rgb.width, rgb.height):
                s += 2
            return s + _score(t.name, _COLOR_HINTS)

        info = _pick(infos, iscore, "camera-info", "topics.info")
        notes.append(f"camera info {info.name}")
    else:
        info = None

    # Pose: TF if present, else the best odometry / pose topic.
    tf_topics = [t.name for t in topics if t.kind in (KIND_TF, KIND_TF_STATIC) and t.count > 0]
    has_dynamic_tf = any(t.kind == KIND_TF and t.count > 0 for t in topics)
    poses = [t for t in topics if t.kind in (KIND_ODOMETRY, KIND_POSE) and t.count > 0]
    if ov.pose_source and ov.pose_source not in ("tf", "auto"):
        pose = need(ov.pose_source, "topics.pose_source")
        if pose.kind not in (KIND_ODOMETRY, KIND_POSE):
            raise InputError(f"{source}: topics.pose_source {pose.name} is a {pose.msgtype}, not Odometry/PoseStamped; use 'tf' or a pose topic")
        pose_source = pose.name
        notes.append(f"poses from {pose.name} ({pose.msgtype}) + static TF to the camera")
    elif ov.pose_source == "tf" or has_dynamic_tf:
        if not tf_topics:
            raise InputError(f"{source}: topics.pose_source tf but the log has no /tf or /tf_static messages")
        pose_source = "tf"
        notes.append(f"poses from TF ({', '.join(tf_topics)})")
    elif poses:
        pose = _pick(poses, lambda t: _score(t.name, _POSE_HINTS) + (1 if t.kind == KIND_ODOMETRY else 0), "pose", "topics.pose_source")
        pose_source = pose.name
        notes.append(f"poses from {pose.name} ({pose.msgtype}) + static TF to the camera")
    else:
        raise InputError(f"{source}: no pose source (no /tf, nav_msgs/Odometry or geometry_msgs/PoseStamped); record TF or odometry, or pass topics.pose_source")
    return TopicChoice(rgb.name, depth.name, info.name if info else None, pose_source, tf_topics, notes)
