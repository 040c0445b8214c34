"""Normalised log messages: what every log reader yields, whatever the log format.

Readers (``rosbag_reader``, ``foxglove_reader``) convert their native messages into these types;
the ingest pipeline (``ingest.py``) only sees these. Image payloads stay encoded until a frame is
actually written, so memory stays bounded.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator, Protocol, Union, Collection

import numpy as np

# Topic kinds, assigned by readers from the message type.
KIND_IMAGE = "image"                  # raw image (sensor_msgs/Image, foxglove.RawImage)
KIND_COMPRESSED = "compressed_image"  # sensor_msgs/CompressedImage, foxglove.CompressedImage
KIND_CAMERA_INFO = "camera_info"      # sensor_msgs/CameraInfo, foxglove.CameraCalibration
KIND_TF = "tf"                        # tf2_msgs/TFMessage on /tf, foxglove.FrameTransform(s)
KIND_TF_STATIC = "tf_static"          # the same on /tf_static (static edges, valid for all time)
KIND_ODOMETRY = "odometry"            # nav_msgs/Odometry
KIND_POSE = "pose"                    # geometry_msgs/PoseStamped, foxglove.PoseInFrame
KIND_OTHER = "other"


@dataclass
class TopicInfo:
    """One topic (ROS) or channel (MCAP) of a log.

    Attributes:
        name: topic name.
        msgtype: message type as the log names it (``sensor_msgs/msg/Image``, ``foxglove.RawImage``).
        kind: one of the ``KIND_*`` constants.
        count: number of messages.
        start_ns, end_ns: first and last log (receive) time, ns; None when the log has no messages.
        encoding: for image topics, the encoding/format of the first message when peeked
            (``rgb8``, ``16UC1``, ``jpeg``, ``png``, ``16UC1; compressedDepth png``...).
        frame_id: header frame id of the first message when peeked.
        width, height: image or calibration size of the first message when peeked.
    """

    name: str
    msgtype: str
    kind: str
    count: int
    start_ns: int | None = None
    end_ns: int | None = None
    encoding: str | None = None
    frame_id: str | None = None
    width: int | None = None
    height: int | None = None

    @property
    def rate_hz(self) -> float | None:
        if self.count > 1 and self.start_ns is not None and self.end_ns is not None and self.end_ns > self.start_ns:
            return (self.count - 1) / ((self.end_ns - self.start_ns) * 1e-9)
        return None


@dataclass
class ImageMsg:
    """An image, still encoded.

    Attributes:
        topic: topic name.
        stamp_ns: header stamp (ns) — used for pairing and pose lookup.
        log_ns: log (receive) time (ns).
        frame_id: header frame id (the optical frame of the camera).
        compressed: False for raw images, True for CompressedImage-like messages.
        encoding: raw: ROS encoding (``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``, ``mono8``, ``mono16``,
            ``16UC1``, ``32FC1``...); compressed: the ``format`` string (``jpeg``, ``png``,
            ``16UC1; compressedDepth png``, ``...; compressedDepth rvl``).
        data: payload bytes.
        width, height: size (raw only; 0 for compressed).
        step: row stride in bytes (raw only).
        is_bigendian: byte order of multi-byte raw pixels.
    """

    topic: str
    stamp_ns: int
    log_ns: int
    frame_id: str
    compressed: bool
    encoding: str
    data: bytes | memoryview | np.ndarray
    width: int = 0
    height: int = 0
    step: int = 0
    is_bigendian: bool = False


@dataclass
class CameraInfoMsg:
    """Camera calibration.

    Attributes:
        K: 9 floats, row-major 3x3 camera matrix.
        D: distortion coefficients (may be empty).
        distortion_model: ``plumb_bob``, ``rational_polynomial``, ``equidistant``... or ``""``.
    """

    topic: str
    stamp_ns: int
    log_ns: int
    frame_id: str
    width: int
    height: int
    K: list[float]
    D: list[float] = field(default_factory=list)
    distortion_model: str = ""


@dataclass
class TransformMsg:
    """One TF edge sample: ``T_parent_child`` (maps child-frame points into the parent frame)."""

    stamp_ns: int
    log_ns: int
    parent: str
    child: str
    T: np.ndarray  # (4, 4)
    static: bool
    topic: str = "/tf"


@dataclass
class PoseMsg:
    """A pose of ``child_frame_id`` in ``frame_id`` (Odometry, PoseStamped, foxglove.PoseInFrame).

    ``child_frame_id`` is None when the message does not name it (PoseStamped, PoseInFrame); the
    ingest pipeline then treats the pose as the pose of the body the user names, or of the camera.
    """

    topic: str
    stamp_ns: int
    log_ns: int
    frame_id: str
    child_frame_id: str | None
    T: np.ndarray  # (4, 4) T_frame_child


Message = Union[ImageMsg, CameraInfoMsg, TransformMsg, PoseMsg]


class LogReader(Protocol):
    """What every log backend provides. Open on construction; use as a context manager."""

    description: str  # e.g. "ROS 1 bag", "ROS 2 bag (mcap)", "Foxglove MCAP (protobuf)"

    def topics(self) -> list[TopicInfo]:
        """All topics with counts, log-time span and (for images/calibration) a peeked first message."""
        ...

    def read(self, topics: Collection[str]) -> Iterator[Message]:
        """Stream the messages of ``topics`` in log-time order, converted to normalised messages.

        A TF message with several transforms yields several :class:`TransformMsg`. Messages of
        kinds that are not understood are skipped.
        """
        ...

    def close(self) -> None: ...

    def __enter__(self) -> "LogReader": ...

    def __exit__(self, *exc) -> None: ...
