"""ROS log backend: ROS 1 ``.bag`` files and ROS 2 bags, read with ``rosbags`` (no ROS needed).

Accepted inputs:

- one or several ROS 1 ``.bag`` files (merged in log-time order);
- a ROS 2 bag directory (``metadata.yaml`` plus ``.db3`` or ``.mcap`` storage files);
- bare ROS 2 storage files (``.db3``, or ``.mcap`` with the ``ros2`` profile), read directly by
  rosbags' storage plugins (no ``metadata.yaml`` needed); a bag directory whose
  ``metadata.yaml`` is missing is read the same way from its storage files.

Files are recognised by their header bytes; a file whose name lacks the suffix rosbags expects
(``x.bag.active``, ``x.log``) is opened through a temporary symlink with the right suffix.

Frame ids lose a leading ``/`` (as tf2 does), so ROS 1 ``/map`` and ROS 2 ``map`` agree.
"""

from __future__ import annotations

import logging
import struct
import tempfile
from collections.abc import Collection, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag1 import Reader as Reader1, ReaderError as ReaderError1
from rosbags.rosbag2 import ReaderError as ReaderError2
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from lookaround_cli.errors import InputError
from lookaround_cli.geometry.se3 import from_quat_trans
from lookaround_cli.io.messages import (
    KIND_CAMERA_INFO, KIND_COMPRESSED, KIND_IMAGE, KIND_ODOMETRY, KIND_OTHER, KIND_POSE, KIND_TF, KIND_TF_STATIC,
    CameraInfoMsg, ImageMsg, Message, PoseMsg, TopicInfo, TransformMsg,
)

log = logging.getLogger(__name__)

ROS1_MAGIC = b"#ROSBAG V2.0"
MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
_SUFFIX = {"ros1": ".bag", "mcap": ".mcap", "sqlite3": ".db3"}

TF_MESSAGE = "tf2_msgs/msg/TFMessage"
_KIND_OF_MSGTYPE = {
    "sensor_msgs/msg/Image": KIND_IMAGE,
    "sensor_msgs/msg/CompressedImage": KIND_COMPRESSED,
    "sensor_msgs/msg/CameraInfo": KIND_CAMERA_INFO,
    TF_MESSAGE: KIND_TF,
    "tf/msg/tfMessage": KIND_TF,  # ROS 1 tf (same layout as tf2_msgs/TFMessage)
    "nav_msgs/msg/Odometry": KIND_ODOMETRY,
    "geometry_msgs/msg/PoseStamped": KIND_POSE,
    "geometry_msgs/msg/PoseWithCovarianceStamped": KIND_POSE,
}
_PEEKED_KINDS = (KIND_IMAGE, KIND_COMPRESSED, KIND_CAMERA_INFO)
def _sqlite_errors() -> tuple[type[Exception], ...]:
    """SQLite errors of a damaged .db3: rosbags reads it through apsw (``CorruptError``...) and sqlite3."""
    import sqlite3

    try:
        import apsw
    except ImportError:  # pragma: no cover - a rosbags that does not use apsw
        return (sqlite3.Error,)
    return (sqlite3.Error, apsw.Error)


# UnicodeDecodeError: a damaged topic name, type or message definition; MemoryError: a damaged record
# length that asks for an impossible allocation; AssertionError: rosbags checks ROS 1 record headers
# with assert.
_READ_ERRORS: tuple[type[Exception], ...] = (AnyReaderError, ReaderError1, ReaderError2, SerdeError, TypesysError, OSError, struct.error,
                UnicodeDecodeError, MemoryError, AssertionError, *_sqlite_errors())


class NotRos2Mcap(InputError):
    """An MCAP file whose profile is not ``ros2`` (e.g. Foxglove protobuf/JSON): use the MCAP reader."""


def ros1_typestore() -> Typestore:
    """The ROS 1 Noetic typestore plus ``tf2_msgs/TFMessage`` (not in rosbags' base set)."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    if TF_MESSAGE not in ts.fielddefs:
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_MESSAGE))
    return ts


def topic_kind(topic: str, msgtype: str) -> str:
    """The ``KIND_*`` of a topic from its message type (TF on ``.../tf_static`` is static)."""
    kind = _KIND_OF_MSGTYPE.get(msgtype, KIND_OTHER)
    if kind == KIND_TF and topic.rstrip("/").rsplit("/", 1)[-1] == "tf_static":
        return KIND_TF_STATIC
    return kind


def _sniff(path: Path) -> str:
    """Storage type of a file from its header: ``ros1``, ``mcap``, ``sqlite3``.

    Raises:
        InputError: unreadable, empty, compressed or unknown files.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None
    if not head:
        raise InputError(f"{path}: file is empty (did the recording start?)")
    if head.startswith(ROS1_MAGIC):
        return "ros1"
    if head.startswith(b"#ROSBAG V"):
        raise InputError(f"{path}: ROS 1 bag format {head[9:12].decode(errors='replace')} is not supported; "
                         "convert it to format 2.0 with ROS 1's `rosbag fix` and retry")
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(SQLITE_MAGIC):
        return "sqlite3"
    if head.startswith(ZSTD_MAGIC):
        raise InputError(f"{path}: file is zstd-compressed; decompress it (`zstd -d {path.name}`) or pass the bag "
                         "directory with its metadata.yaml")
    raise InputError(f"{path}: not a ROS log (header is neither ROS 1 bag, MCAP nor SQLite); is the file complete?")


def _mcap_profile(path: Path) -> str | None:
    """The profile string of an MCAP file's header record (``ros2``, ``""`` for Foxglove...)."""
    try:
        with open(path, "rb") as f:
            head = f.read(8 + 1 + 8 + 4 + 256)
    except OSError:
        return None
    if not head.startswith(MCAP_MAGIC) or len(head) < 21 or head[8] != 0x01:
        return None
    (n,) = struct.unpack_from("<I", head, 17)
    return head[21:21 + n].decode("utf-8", errors="replace")


def _strip(frame: str) -> str:
    return frame[1:] if frame.startswith("/") else frame


def _stamp_ns(stamp: Any) -> int:
    nsec: Any = getattr(stamp, "nanosec", None)
    if nsec is None:
        nsec = getattr(stamp, "nsec", 0)
    return int(stamp.sec) * 1_000_000_000 + int(nsec)


def _pose_T(pose: Any) -> np.ndarray:
    p, q = pose.position, pose.orientation
    return from_quat_trans(np.array([q.x, q.y, q.z, q.w]), np.array([p.x, p.y, p.z]))


def _transform_T(tf: Any) -> np.ndarray:
    t, q = tf.translation, tf.rotation
    return from_quat_trans(np.array([q.x, q.y, q.z, q.w]), np.array([t.x, t.y, t.z]))


def _field(msg: Any, upper: str) -> Any:
    """A CameraInfo matrix field: ROS 1 names it ``K``, ROS 2 ``k``."""
    value = getattr(msg, upper, None)
    return getattr(msg, upper.lower()) if value is None else value


class _Span:
    """Per-connection first/last log time, from the storages' indexes (no message is read)."""

    def __init__(self) -> None:
        self._cache: dict[int, dict[Any, tuple[int, int]]] = {}

    def of(self, conn: Any) -> tuple[int, int] | None:
        owner = conn.owner
        try:
            if isinstance(owner, Reader1):
                idx = owner.indexes.get(conn.id) or []
                return (idx[0].time, idx[-1].time) if idx else None
            if hasattr(owner, "storages"):  # rosbag2 DirectoryReader: merge over its storage files
                spans = [self.of(c) for s in owner.storages for c in s.connections
                         if c.topic == conn.topic and c.msgtype == conn.msgtype]
                found = [s for s in spans if s is not None]
                return (min(s[0] for s in found), max(s[1] for s in found)) if found else None
            if hasattr(owner, "dbconn"):
                return self._sqlite(owner, conn)
            if hasattr(owner, "chunks"):
                return self._mcap(owner).get(conn.id)
        except Exception as e:  # indexes are an optimisation; the caller falls back to the bag span
            log.debug("no per-topic time span for %s: %s", conn.topic, e)
        return None

    @staticmethod
    def _sqlite(owner: Any, conn: Any) -> tuple[int, int] | None:
        # ORDER BY + LIMIT walks rosbag2's timestamp index instead of scanning the table.
        q = "SELECT timestamp FROM messages WHERE topic_id = ? ORDER BY timestamp {} LIMIT 1"
        first = owner.dbconn.execute(q.format("ASC"), (conn.id,)).fetchone()
        last = owner.dbconn.execute(q.format("DESC"), (conn.id,)).fetchone()
        return (int(first[0]), int(last[0])) if first and last else None

    def _mcap(self, owner: Any) -> dict[int, tuple[int, int]]:
        key = id(owner)
        if key not in self._cache:
            spans: dict[int, tuple[int, int]] = {}
            with open(owner.path, "rb") as f:  # own handle: never move the reader's file position
                for chunk in owner.chunks:
                    for cid, offset in chunk.message_index_offsets.items():
                        # Message Index record: op(1) len(8) channel_id(2) records_len(4) [(log_time, offset)]
                        f.seek(offset + 9 + 2)
                        (n,) = struct.unpack("<I", f.read(4))
                        if n < 16:
                            continue
                        times = np.frombuffer(f.read(n), dtype="<u8")[0::2]
                        lo, hi = int(times.min()), int(times.max())
                        old = spans.get(cid)
                        spans[cid] = (lo, hi) if old is None else (min(old[0], lo), max(old[1], hi))
            self._cache[key] = spans
        return self._cache[key]


class RosbagReader:
    """Read ROS 1 / ROS 2 logs as normalised messages (a :class:`~lookaround_cli.io.messages.LogReader`).

    Args:
        paths: one path or several: ROS 1 ``.bag`` files (merged), one ROS 2 bag directory, or
            ROS 2 storage files (``.db3``/``.mcap``) of one recording.

    Raises:
        NotRos2Mcap: an MCAP file whose profile is not ``ros2``.
        InputError: missing, unreadable, unindexed, truncated or mixed inputs; the message says
            which file and what to run (``rosbag reindex``, ``ros2 bag reindex``, ``mcap recover``).
    """

    def __init__(self, paths: str | Path | Sequence[str | Path]) -> None:
        if isinstance(paths, (str, Path)):
            paths = [paths]
        self.paths = [Path(p) for p in paths]
        if not self.paths:
            raise InputError("no input log given")
        self._tmp: tempfile.TemporaryDirectory | None = None
        self._topics: list[TopicInfo] | None = None
        self._warned: set[str] = set()
        self.is_ros1, files, note = self._resolve()
        self._files = files  # (given path, storage type) of each storage file
        self._open_paths = self._openable(files)
        default = ros1_typestore() if self.is_ros1 else get_typestore(Stores.ROS2_HUMBLE)
        try:
            # Logs without embedded definitions (ROS 2 Humble sqlite3) use the standard ones.
            self._reader = AnyReader(self._open_paths, default_typestore=default)
            self._reader.open()
        except _READ_ERRORS + (KeyError,) as e:  # KeyError: a damaged definition naming an unknown type
            error = self._open_error(e)
            self._cleanup()
            raise error from None
        except BaseException:
            self._cleanup()
            raise
        self.description = self._describe(note)

    # -- opening --------------------------------------------------------------------------------

    def _resolve(self) -> tuple[bool, list[tuple[Path, str]], str]:
        """Check the inputs and list the storage files: (is ROS 1, [(file, type)], note)."""
        files: list[tuple[Path, str]] = []
        note = ""
        for p in self.paths:
            if not p.exists():
                raise InputError(f"{p}: no such file or directory")
            if p.is_dir():
                found = sorted(x for x in p.iterdir() if x.suffix in (".db3", ".mcap") and x.is_file())
                if (p / "metadata.yaml").is_file():
                    kinds = {_sniff(x) for x in found} or {"dir"}
                    files.append((p, "dir:" + "/".join(sorted(kinds))))
                    for x in found:
                        self._check_mcap(x)
                    continue
                if not found:
                    raise InputError(f"{p}: not a ROS 2 bag directory (no metadata.yaml and no .db3/.mcap files)")
                note = " without metadata.yaml, storage files read directly"
                files.extend((x, _sniff(x)) for x in found)
            else:
                files.append((p, _sniff(p)))
        for f, kind in files:
            if kind == "mcap":
                self._check_mcap(f)
        is_ros1 = files[0][1] == "ros1"
        if any((kind == "ros1") != is_ros1 for _, kind in files):
            raise InputError("inputs mix ROS 1 bags and ROS 2 logs; ingest them separately")
        if len(files) > 1 and any(kind.startswith("dir") for _, kind in files):
            raise InputError("give one ROS 2 bag directory at a time (its split files are read together)")
        return is_ros1, files, note

    @staticmethod
    def _check_mcap(path: Path) -> None:
        profile = _mcap_profile(path)
        if profile is not None and profile != "ros2":
            raise NotRos2Mcap(f"{path}: MCAP profile is {profile!r}, not 'ros2' (a Foxglove MCAP?); "
                              "read it with the Foxglove MCAP reader (`fmt` mcap)")

    def _openable(self, files: list[tuple[Path, str]]) -> list[Path]:
        """Paths rosbags can open: files with the suffix it expects, via symlinks when needed."""
        out = []
        for i, (path, kind) in enumerate(files):
            want = _SUFFIX.get(kind)
            if want is None or path.suffix == want:
                out.append(path)
                continue
            if self._tmp is None:
                self._tmp = tempfile.TemporaryDirectory(prefix="lookaround-rosbag-")
            link = Path(self._tmp.name) / f"{i:03d}_{path.name}{want}"
            link.symlink_to(path.resolve())
            out.append(link)
        return out

    def _open_error(self, err: Exception) -> InputError:
        text = " ".join(" ".join(str(a) for a in err.args).split()) or type(err).__name__
        if isinstance(err, MemoryError):
            text = "a record length in the file is impossibly large"
        if len(text) > 200:  # a library message may quote a whole message definition: keep the line short
            text = text[:200] + "..."
        if isinstance(err, PermissionError):
            return InputError(f"{err.filename or self.paths[0]}: permission denied")
        if "Profile is not ros2" in text:
            return NotRos2Mcap(f"{self.paths[0]}: MCAP profile is not 'ros2'; read it with the Foxglove MCAP reader")
        if self.is_ros1:
            path = self._failing_ros1_file() or self.paths[0]
            if "not indexed" in text:
                return InputError(f"{path}: ROS 1 bag is not indexed (the recording was interrupted?); "
                                  f"run `rosbag reindex {path}` and retry")
            return InputError(f"{path}: cannot read ROS 1 bag ({text}); it is truncated or damaged: "
                              f"run `rosbag reindex {path}` and retry")
        path = self.paths[0]
        mcaps = [f for f, k in self._files if k == "mcap"]
        if self._files[0][1] == "dir:mcap":
            mcaps = sorted(path.glob("*.mcap"))
        if mcaps and any(w in text for w in ("magic", "footer", "Truncated", "summary", "MCAP")):
            names = " ".join(str(m) for m in mcaps)
            target = mcaps[0] if len(mcaps) == 1 else "FILE"
            return InputError(f"{names}: MCAP file is truncated or was not closed (interrupted recording?) ({text}); "
                              f"recover it with `mcap recover {target} -o fixed.mcap` and read the fixed file "
                              f"(`ros2 bag reindex` a bag folder afterwards to rebuild its metadata.yaml)")
        if path.is_dir():
            return InputError(f"{path}: cannot read ROS 2 bag ({text}); if the recording was interrupted or "
                              f"metadata.yaml is stale, run `ros2 bag reindex {path}` and retry")
        return InputError(f"{path}: cannot read ROS 2 storage file ({text}); it is truncated or damaged (an "
                          "interrupted copy?); copy it again, or if it came from an interrupted recording put it in "
                          "its bag folder and run `ros2 bag reindex FOLDER`")

    def _failing_ros1_file(self) -> Path | None:
        """Which ROS 1 bag of several fails to open (only used to word an error)."""
        for (given, _), p in zip(self._files, self._open_paths):
            try:
                with Reader1(p):
                    pass
            except Exception:
                return given
        return None

    def _describe(self, note: str) -> str:
        if self.is_ros1:
            n = len(self._files)
            return "ROS 1 bag" if n == 1 else f"ROS 1 bags ({n} files, merged)"
        kinds = {k.split(":", 1)[-1] for _, k in self._files}
        storage = "/".join(sorted(kinds))
        where = "bag" if any(k.startswith("dir") for _, k in self._files) else "storage file"
        if where == "storage file" and len(self._files) > 1:
            where = f"storage files ({len(self._files)})"
        return f"ROS 2 {where} ({storage}){note}"

    # -- LogReader --------------------------------------------------------------------------------

    def topics(self) -> list[TopicInfo]:
        """All topics: type, kind, count, log-time span; image/calibration topics are peeked.

        Returns:
            One :class:`TopicInfo` per topic name (connections of several files merged), sorted
            by name.
        """
        if self._topics is not None:
            return list(self._topics)
        spans = _Span()
        by_topic: dict[str, list[Any]] = {}
        for conn in self._reader.connections:
            by_topic.setdefault(conn.topic, []).append(conn)
        bag_span = None
        if self._reader.message_count:
            bag_span = (self._reader.start_time, self._reader.end_time - 1)
        out = []
        for name in sorted(by_topic):
            conns = by_topic[name]
            msgtype = conns[0].msgtype
            count = sum(max(int(c.msgcount), 0) for c in conns)
            found = [s for s in (spans.of(c) for c in conns) if s is not None]
            span = (min(s[0] for s in found), max(s[1] for s in found)) if found else (bag_span if count else None)
            info = TopicInfo(name=name, msgtype=msgtype, kind=topic_kind(name, msgtype), count=count,
                             start_ns=span[0] if span else None, end_ns=span[1] if span else None)
            if info.kind in _PEEKED_KINDS and count:
                self._peek(info, conns)
            out.append(info)
        self._topics = out
        return list(out)

    def _peek(self, info: TopicInfo, conns: list[Any]) -> None:
        """Fill encoding, frame id and size from the first message of an image/calibration topic."""
        gen = self._reader.messages(connections=conns)
        try:
            conn, _, raw = next(gen)
            msg: Any = self._reader.deserialize(raw, conn.msgtype)
        except StopIteration:
            return
        except _READ_ERRORS + (KeyError,) as e:
            log.warning("%s: cannot read the first message of %s: %s", self.paths[0], info.name, e)
            return
        finally:
            gen.close()
        info.frame_id = _strip(msg.header.frame_id)
        if info.kind == KIND_COMPRESSED:
            info.encoding = msg.format
            size = _compressed_size(msg.data)
            if size:
                info.width, info.height = size
        else:
            info.width, info.height = int(msg.width), int(msg.height)
            if info.kind == KIND_IMAGE:
                info.encoding = msg.encoding

    def read(self, topics: Collection[str]) -> Iterator[Message]:
        """Stream the messages of ``topics`` in log-time order as normalised messages.

        Memory stays bounded: messages are deserialised one at a time and image payloads are
        the deserialised arrays (views of the raw message, not copies).

        Raises:
            InputError: unknown topic names, or a log that turns out damaged while reading.
        """
        wanted = set(topics)
        if not wanted:
            return
        known = {c.topic for c in self._reader.connections}
        if not known:
            raise InputError(f"{self.paths[0]}: the log holds no topics (an interrupted recording?); "
                             f"{'`rosbag reindex` it' if self.is_ros1 else '`ros2 bag reindex` its folder'} and retry")
        if unknown := sorted(wanted - known):
            raise InputError(f"{self.paths[0]}: no topic {', '.join(unknown)} in the log; "
                             f"available: {', '.join(sorted(known))}")
        conns = [c for c in self._reader.connections
                 if c.topic in wanted and topic_kind(c.topic, c.msgtype) != KIND_OTHER]
        if not conns:
            return
        kinds = {(c.topic, c.msgtype): topic_kind(c.topic, c.msgtype) for c in conns}
        stream = self._reader.messages(connections=conns)
        while True:
            try:
                item = next(stream, None)
            except _READ_ERRORS as e:
                raise self._read_error(e) from None
            if item is None:
                return
            conn, log_ns, raw = item
            try:
                msg = self._reader.deserialize(raw, conn.msgtype)
            except _READ_ERRORS + (KeyError,) as e:
                raise InputError(f"{self.paths[0]}: topic {conn.topic}: cannot decode a {conn.msgtype} message "
                                 f"({e}); the log is damaged or its message definition is wrong") from None
            try:
                converted = list(self._convert(kinds[(conn.topic, conn.msgtype)], conn.topic, int(log_ns), msg))
            except (AttributeError, TypeError) as e:
                raise InputError(f"{self.paths[0]}: topic {conn.topic}: a {conn.msgtype} message lacks the fields of "
                                 f"its type ({e}); the log's message definition is damaged") from None
            yield from converted

    def _read_error(self, err: Exception) -> InputError:
        hint = f"`rosbag reindex {self.paths[0]}`" if self.is_ros1 else f"`ros2 bag reindex {self.paths[0]}`"
        return InputError(f"{self.paths[0]}: error while reading ({err}); the log is truncated or damaged: "
                          f"try {hint} and retry")

    def _warn_once(self, topic: str, what: str) -> None:
        if topic not in self._warned:
            self._warned.add(topic)
            log.warning("%s: topic %s: %s (further such messages skipped silently)", self.paths[0], topic, what)

    def _convert(self, kind: str, topic: str, log_ns: int, msg: Any) -> Iterator[Message]:
        if kind == KIND_IMAGE:
            yield ImageMsg(topic=topic, stamp_ns=_stamp_ns(msg.header.stamp), log_ns=log_ns,
                           frame_id=_strip(msg.header.frame_id), compressed=False, encoding=msg.encoding,
                           data=msg.data, width=int(msg.width), height=int(msg.height), step=int(msg.step),
                           is_bigendian=bool(msg.is_bigendian))
        elif kind == KIND_COMPRESSED:
            yield ImageMsg(topic=topic, stamp_ns=_stamp_ns(msg.header.stamp), log_ns=log_ns,
                           frame_id=_strip(msg.header.frame_id), compressed=True, encoding=msg.format,
                           data=msg.data)
        elif kind == KIND_CAMERA_INFO:
            yield CameraInfoMsg(topic=topic, stamp_ns=_stamp_ns(msg.header.stamp), log_ns=log_ns,
                                frame_id=_strip(msg.header.frame_id), width=int(msg.width), height=int(msg.height),
                                K=[float(x) for x in _field(msg, "K")], D=[float(x) for x in _field(msg, "D")],
                                distortion_model=str(msg.distortion_model))
        elif kind in (KIND_TF, KIND_TF_STATIC):
            for tf in msg.transforms:
                try:
                    T = _transform_T(tf.transform)
                except ValueError as e:
                    self._warn_once(topic, f"skipped transform {tf.header.frame_id}->{tf.child_frame_id}: {e}")
                    continue
                yield TransformMsg(stamp_ns=_stamp_ns(tf.header.stamp), log_ns=log_ns,
                                   parent=_strip(tf.header.frame_id), child=_strip(tf.child_frame_id), T=T,
                                   static=kind == KIND_TF_STATIC, topic=topic)
        elif kind in (KIND_ODOMETRY, KIND_POSE):
            pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose  # *WithCovariance nest once more
            try:
                T = _pose_T(pose)
            except ValueError as e:
                self._warn_once(topic, f"skipped pose: {e}")
                return
            child = _strip(msg.child_frame_id) if kind == KIND_ODOMETRY else None
            yield PoseMsg(topic=topic, stamp_ns=_stamp_ns(msg.header.stamp), log_ns=log_ns,
                          frame_id=_strip(msg.header.frame_id), child_frame_id=child, T=T)

    # -- lifetime ---------------------------------------------------------------------------------

    def _cleanup(self) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def close(self) -> None:
        """Close the log (idempotent)."""
        if self._reader.stack is not None:
            self._reader.close()
        self._cleanup()

    def __enter__(self) -> "RosbagReader":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _compressed_size(data: Any) -> tuple[int, int] | None:
    """(width, height) of a compressed payload: PNG header (also after a compressedDepth
    ConfigHeader) or, failing that, a full decode."""
    buf = np.asarray(data, dtype=np.uint8).reshape(-1) if not isinstance(data, (bytes, memoryview)) else np.frombuffer(data, np.uint8)
    for off in (0, 12):
        head = buf[off:off + 24].tobytes()
        if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
            w, h = struct.unpack(">II", head[16:24])
            return int(w), int(h)
    try:
        import cv2

        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    except Exception:
        return None
    return (int(img.shape[1]), int(img.shape[0])) if img is not None else None
