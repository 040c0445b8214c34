"""Writing ROS logs (ROS 1 ``.bag``, ROS 2 bag directories in sqlite3 or MCAP) with ``rosbags``.

Used by tests, by the ingest benchmark and by the simulator's recorder. Messages are built with
the standard message definitions (``ROS1_NOETIC`` for ROS 1, ``ROS2_HUMBLE`` for ROS 2) and
serialised exactly as ROS would (``ros1`` or ``cdr``), so the logs read back through any ROS
tool as well as through :class:`~lookaround_cli.io.rosbag_reader.RosbagReader`.

Example::

    with RosLogWriter(tmp / "run", storage="mcap") as w:
        w.write_tf(t, [("map", "odom", T_map_odom), ("odom", "base_link", T_odom_base)])
        w.write_tf(t, [("base_link", "camera_optical", T_base_cam)], static=True)
        w.write_camera_info("/cam/camera_info", t, "camera_optical", intr)
        w.write_image("/cam/color", t, "camera_optical", rgb, "rgb8")
        w.write_image("/cam/depth", t, "camera_optical", depth_mm, "16UC1")
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import Any, Iterable, Sequence

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from lookaround_cli.errors import OutputExistsError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.geometry.se3 import to_quat_trans
from lookaround_cli.io.rosbag_reader import ros1_typestore

STORAGES = ("ros1", "sqlite3", "mcap")

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"

# /tf_static is latched (ROS 1) / transient-local (ROS 2) so that players re-send it to late joiners.
_INF = QosTime(2147483647, 4294967295)
_LATCHED_QOS = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                   _INF, _INF, QosLiveliness.AUTOMATIC, _INF, avoid_ros_namespace_conventions=False)

# Raw encodings the writer produces: (input kind, numpy dtype, channels).
_RAW_ENCODINGS: dict[str, tuple[str, str, int]] = {
    "rgb8": ("rgb", "u1", 3), "bgr8": ("rgb", "u1", 3), "rgba8": ("rgb", "u1", 4), "bgra8": ("rgb", "u1", 4),
    "mono8": ("grey", "u1", 1),
    "rgb16": ("rgb16", "u2", 3), "bgr16": ("rgb16", "u2", 3), "mono16": ("grey16", "u2", 1),
    "16UC1": ("grey16", "u2", 1), "32FC1": ("float", "f4", 1),
    "bayer_rggb8": ("rgb", "u1", 1), "bayer_bggr8": ("rgb", "u1", 1),
    "bayer_gbrg8": ("rgb", "u1", 1), "bayer_grbg8": ("rgb", "u1", 1),
}
# Which RGB channel sits at each position of the 2x2 Bayer tile (row-major).
_BAYER_TILES = {"bayer_rggb8": (0, 1, 1, 2), "bayer_bggr8": (2, 1, 1, 0),
                "bayer_gbrg8": (1, 2, 0, 1), "bayer_grbg8": (1, 0, 2, 1)}
_PAD_BYTE = 0xEE  # row padding filler: visible garbage if a reader ignores ``step``


def _storage_of(path: Path, storage: str) -> str:
    if storage == "auto":
        return "ros1" if path.suffix == ".bag" else "mcap"
    if storage not in STORAGES:
        raise ValueError(f"storage must be one of {STORAGES} or 'auto', got {storage!r}")
    return storage


def image_payload(array: np.ndarray, encoding: str, step: int | None = None,
                  bigendian: bool = False) -> tuple[np.ndarray, int, int, int]:
    """Serialise an array to the pixel bytes of a raw ``sensor_msgs/Image``.

    Args:
        array: ``rgb8``/``bgr8``/``rgba8``/``bgra8``/``bayer_*8``: (H, W, 3) uint8 RGB (converted
            to the encoding's layout; alpha 255; Bayer mosaicked); ``mono8``: (H, W) uint8;
            ``rgb16``/``bgr16``: (H, W, 3) uint16 RGB; ``16UC1``/``mono16``: (H, W) uint16
            (millimetres for depth); ``32FC1``: (H, W) float32 metres.
        encoding: one of the keys above.
        step: row stride in bytes (default: no padding); padding bytes are filled with 0xEE.
        bigendian: store multi-byte pixels big-endian.

    Returns:
        ``(data, height, width, step)`` with ``data`` a flat uint8 array of ``step * height`` bytes.
    """
    spec = _RAW_ENCODINGS.get(encoding)
    if spec is None:
        raise ValueError(f"unsupported encoding {encoding!r}; supported: {sorted(_RAW_ENCODINGS)}")
    kind, dtype, channels = spec
    a = np.asarray(array)
    expect_ndim = 3 if kind in ("rgb", "rgb16") else 2
    expect_dtype = {"rgb": np.uint8, "grey": np.uint8, "rgb16": np.uint16, "grey16": np.uint16, "float": np.float32}[kind]
    if a.ndim != expect_ndim or a.dtype != expect_dtype or (expect_ndim == 3 and a.shape[2] != 3):
        raise ValueError(f"{encoding}: expected {'(H, W, 3)' if expect_ndim == 3 else '(H, W)'} {np.dtype(expect_dtype)}, "
                         f"got {a.dtype} {a.shape}")
    h, w = a.shape[:2]
    if encoding in _BAYER_TILES:
        tile = _BAYER_TILES[encoding]
        px = np.empty((h, w), np.uint8)
        for k, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            px[dy::2, dx::2] = a[dy::2, dx::2, tile[k]]
    elif channels == 4:
        alpha = np.full((h, w, 1), 255, np.uint8)
        px = np.concatenate([a[..., ::-1] if encoding == "bgra8" else a, alpha], axis=2)
    elif encoding.startswith("bgr"):
        px = a[..., ::-1]
    else:
        px = a
    px = np.ascontiguousarray(px, dtype=np.dtype(dtype).newbyteorder(">" if bigendian else "<"))
    row_bytes = w * channels * px.dtype.itemsize
    step = row_bytes if step is None else int(step)
    if step < row_bytes:
        raise ValueError(f"step {step} < width * bytes_per_pixel = {row_bytes}")
    rows = px.view(np.uint8).reshape(h, row_bytes)
    if step > row_bytes:
        padded = np.full((h, step), _PAD_BYTE, np.uint8)
        padded[:, :row_bytes] = rows
        rows = padded
    return rows.reshape(-1), h, w, step


class RosLogWriter:
    """Write a ROS log with rosbags' own writers.

    Args:
        path: ``.bag`` file (ROS 1) or bag directory (ROS 2); must not exist.
        storage: ``"ros1"``, ``"sqlite3"``, ``"mcap"``, or ``"auto"`` (``.bag`` suffix -> ROS 1,
            otherwise a ROS 2 MCAP bag).

    Use as a context manager; on an exception the log is left unfinished (see :meth:`abort`).
    Stamps and log times are integer nanoseconds; the log (receive) time defaults to the header
    stamp. ROS 2 bags get rosbag2 metadata version 9 (the newest rosbags writes).

    Raises:
        OutputExistsError: if ``path`` exists.
    """

    def __init__(self, path: Path | str, storage: str = "auto") -> None:
        self.path = Path(path)
        if self.path.exists():
            raise OutputExistsError(f"{self.path}: exists; ROS logs are never overwritten, choose another path or delete it")
        self.storage = _storage_of(self.path, storage)
        self.is_ros1 = self.storage == "ros1"
        self.typestore = ros1_typestore() if self.is_ros1 else get_typestore(Stores.ROS2_HUMBLE)
        if self.is_ros1:
            self._writer: Writer1 | Writer2 = Writer1(self.path)
        else:
            plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
            self._writer = Writer2(self.path, version=Writer2.VERSION_LATEST, storage_plugin=plugin)
        self._writer.open()
        self._connections: dict[tuple[str, str], Any] = {}
        self._seq: dict[str, int] = {}
        self._open = True

    # -- plumbing -----------------------------------------------------------------------------

    def __enter__(self) -> "RosLogWriter":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def close(self) -> None:
        """Finish the log (writes index / metadata.yaml)."""
        if self._open:
            self._open = False
            self._writer.close()

    def abort(self) -> None:
        """Stop without finishing the log, as an interrupted recording would.

        ROS 1: an unindexed bag (needs ``rosbag reindex``); ROS 2: no ``metadata.yaml``, an MCAP
        file without its summary and footer, or an sqlite3 file without the uncommitted messages.
        """
        if self._open:
            self._open = False
            self._writer.abort()

    def _connection(self, topic: str, msgtype: str, latched: bool = False) -> Any:
        key = (topic, msgtype)
        conn = self._connections.get(key)
        if conn is None:
            if isinstance(self._writer, Writer1):  # is_ros1
                conn = self._writer.add_connection(topic, msgtype, typestore=self.typestore,
                                                   latching=1 if latched else None)
            else:
                conn = self._writer.add_connection(topic, msgtype, typestore=self.typestore,
                                                   offered_qos_profiles=[_LATCHED_QOS] if latched else ())
            self._connections[key] = conn
        return conn

    def _msg(self, msgtype: str, **fields: Any) -> Any:
        return self.typestore.types[msgtype](**fields)

    def _header(self, topic: str, stamp_ns: int, frame_id: str) -> Any:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        stamp = self._msg("builtin_interfaces/msg/Time", sec=sec, nanosec=nsec)
        if self.is_ros1:
            seq = self._seq.get(topic, 0)
            self._seq[topic] = seq + 1
            return self._msg("std_msgs/msg/Header", seq=seq, stamp=stamp, frame_id=frame_id)
        return self._msg("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)

    def _write(self, topic: str, msgtype: str, msg: Any, log_ns: int, latched: bool = False) -> None:
        if not self._open:
            raise RuntimeError(f"{self.path}: writer is closed")
        conn = self._connection(topic, msgtype, latched)
        if self.is_ros1:
            raw = self.typestore.serialize_ros1(msg, msgtype)
        else:
            raw = self.typestore.serialize_cdr(msg, msgtype)
        self._writer.write(conn, int(log_ns), raw)

    def _pose(self, T: np.ndarray) -> Any:
        q, t = to_quat_trans(np.asarray(T, dtype=np.float64))
        return self._msg(
            "geometry_msgs/msg/Pose",
            position=self._msg("geometry_msgs/msg/Point", x=float(t[0]), y=float(t[1]), z=float(t[2])),
            orientation=self._msg("geometry_msgs/msg/Quaternion", x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
        )

    # -- public API -----------------------------------------------------------------------------

    def write_image(self, topic: str, stamp_ns: int, frame_id: str, array: np.ndarray, encoding: str,
                    step: int | None = None, bigendian: bool = False, log_ns: int | None = None) -> None:
        """Write a raw ``sensor_msgs/Image``.

        Args:
            topic: topic name.
            stamp_ns: header stamp (ns).
            frame_id: header frame id (the camera's optical frame).
            array: pixels, see :func:`image_payload` (RGB uint8, uint16 mm, float32 m...).
            encoding: ROS encoding (``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``, ``mono8``, ``rgb16``,
                ``bgr16``, ``mono16``, ``16UC1``, ``32FC1``, ``bayer_rggb8``...).
            step: row stride in bytes; larger than the row size adds padding.
            bigendian: store multi-byte pixels big-endian (sets ``is_bigendian``).
            log_ns: log (receive) time (ns); default ``stamp_ns``.
        """
        data, h, w, step = image_payload(array, encoding, step, bigendian)
        msg = self._msg(IMAGE, header=self._header(topic, stamp_ns, frame_id), height=h, width=w,
                        encoding=encoding, is_bigendian=int(bool(bigendian)), step=step, data=data)
        self._write(topic, IMAGE, msg, stamp_ns if log_ns is None else log_ns)

    def write_compressed_image(self, topic: str, stamp_ns: int, frame_id: str, data: bytes, fmt: str,
                               log_ns: int | None = None) -> None:
        """Write a ``sensor_msgs/CompressedImage``.

        Args:
            data: the payload (JPEG/PNG bytes, or a compressedDepth payload from
                :func:`~lookaround_cli.io.image_codecs.encode_compressed_depth`).
            fmt: the ``format`` string (``jpeg``, ``rgb8; jpeg compressed bgr8``,
                ``16UC1; compressedDepth png``...).
            Other arguments as for :meth:`write_image`.
        """
        msg = self._msg(COMPRESSED, header=self._header(topic, stamp_ns, frame_id), format=fmt,
                        data=np.frombuffer(bytes(data), dtype=np.uint8))
        self._write(topic, COMPRESSED, msg, stamp_ns if log_ns is None else log_ns)

    def write_compressed_color(self, topic: str, stamp_ns: int, frame_id: str, rgb: np.ndarray,
                               codec: str = "jpeg", quality: int = 95, log_ns: int | None = None) -> None:
        """Encode (H, W, 3) uint8 RGB as ``compressed_image_transport`` does and write it."""
        from lookaround_cli.io.image_codecs import encode_compressed_color

        data, fmt = encode_compressed_color(rgb, codec, quality)
        self.write_compressed_image(topic, stamp_ns, frame_id, data, fmt, log_ns)

    def write_camera_info(self, topic: str, stamp_ns: int, frame_id: str, intr: Intrinsics,
                          D: Sequence[float] = (), model: str = "plumb_bob", log_ns: int | None = None) -> None:
        """Write a ``sensor_msgs/CameraInfo`` for pinhole intrinsics.

        Args:
            intr: intrinsics (px); ``K`` and ``P`` are built from them, ``R`` is identity.
            D: distortion coefficients (empty = none).
            model: ``distortion_model`` string.
            Other arguments as for :meth:`write_image`.
        """
        K = intr.K.reshape(-1).astype(np.float64)
        P = np.hstack([intr.K, np.zeros((3, 1))]).reshape(-1).astype(np.float64)
        R = np.eye(3).reshape(-1)
        mats = {"D": np.asarray(D, dtype=np.float64), "K": K, "R": R, "P": P}
        if not self.is_ros1:
            mats = {k.lower(): v for k, v in mats.items()}
        roi = self._msg("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        msg = self._msg(CAMERA_INFO, header=self._header(topic, stamp_ns, frame_id), height=int(intr.height),
                        width=int(intr.width), distortion_model=model, binning_x=0, binning_y=0, roi=roi, **mats)
        self._write(topic, CAMERA_INFO, msg, stamp_ns if log_ns is None else log_ns)

    def write_tf(self, stamp_ns: int, transforms: Iterable[tuple[str, str, np.ndarray]], static: bool = False,
                 log_ns: int | None = None, topic: str | None = None) -> None:
        """Write one ``tf2_msgs/TFMessage``.

        Args:
            stamp_ns: stamp of every transform (ns).
            transforms: ``(parent, child, T_parent_child)`` with T (4, 4) mapping child-frame points
                into the parent frame.
            static: write to ``/tf_static`` (latched) instead of ``/tf``.
            log_ns: log time (ns); default ``stamp_ns``.
            topic: override the topic name.
        """
        topic = topic or ("/tf_static" if static else "/tf")
        items = []
        for parent, child, T in transforms:
            q, t = to_quat_trans(np.asarray(T, dtype=np.float64))
            tf = self._msg(
                "geometry_msgs/msg/Transform",
                translation=self._msg("geometry_msgs/msg/Vector3", x=float(t[0]), y=float(t[1]), z=float(t[2])),
                rotation=self._msg("geometry_msgs/msg/Quaternion", x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
            )
            items.append(self._msg("geometry_msgs/msg/TransformStamped", header=self._header(topic, stamp_ns, parent),
                                   child_frame_id=child, transform=tf))
        self._write(topic, TF_MESSAGE, self._msg(TF_MESSAGE, transforms=items),
                    stamp_ns if log_ns is None else log_ns, latched=static)

    def write_odometry(self, topic: str, stamp_ns: int, frame_id: str, child_frame_id: str, T: np.ndarray,
                       log_ns: int | None = None) -> None:
        """Write a ``nav_msgs/Odometry`` with pose ``T_frame_child`` (4, 4), zero twist and covariances."""
        pose = self._msg("geometry_msgs/msg/PoseWithCovariance", pose=self._pose(T), covariance=np.zeros(36))
        zero = self._msg("geometry_msgs/msg/Vector3", x=0.0, y=0.0, z=0.0)
        twist = self._msg("geometry_msgs/msg/TwistWithCovariance",
                          twist=self._msg("geometry_msgs/msg/Twist", linear=zero, angular=zero), covariance=np.zeros(36))
        msg = self._msg(ODOMETRY, header=self._header(topic, stamp_ns, frame_id), child_frame_id=child_frame_id,
                        pose=pose, twist=twist)
        self._write(topic, ODOMETRY, msg, stamp_ns if log_ns is None else log_ns)

    def write_pose(self, topic: str, stamp_ns: int, frame_id: str, T: np.ndarray, with_covariance: bool = False,
                   log_ns: int | None = None) -> None:
        """Write a ``geometry_msgs/PoseStamped`` (or ``PoseWithCovarianceStamped``) with pose T (4, 4)."""
        header = self._header(topic, stamp_ns, frame_id)
        if with_covariance:
            pose = self._msg("geometry_msgs/msg/PoseWithCovariance", pose=self._pose(T), covariance=np.zeros(36))
            msgtype, msg = POSE_COV_STAMPED, self._msg(POSE_COV_STAMPED, header=header, pose=pose)
        else:
            msgtype, msg = POSE_STAMPED, self._msg(POSE_STAMPED, header=header, pose=self._pose(T))
        self._write(topic, msgtype, msg, stamp_ns if log_ns is None else log_ns)


def storage_file(bag_dir: Path | str) -> Path:
    """The single storage file (``*.db3`` / ``*.mcap``) of a ROS 2 bag directory written here."""
    files = sorted(p for p in Path(bag_dir).iterdir() if p.suffix in (".db3", ".mcap"))
    if len(files) != 1:
        raise FileNotFoundError(f"{bag_dir}: expected one .db3/.mcap file, found {[p.name for p in files]}")
    return files[0]


__all__ = ["RosLogWriter", "image_payload", "storage_file", "STORAGES"]
