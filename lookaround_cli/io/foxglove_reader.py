"""Reader for MCAP files with Foxglove schemas (protobuf or JSON encoded), i.e. MCAP without the
``ros2`` profile.

Supported schemas and what they become (see ``messages.py``):

============================  =====================  =========================================
schema                        kind                   normalised message
============================  =====================  =========================================
``foxglove.RawImage``         ``KIND_IMAGE``         :class:`ImageMsg` (``compressed=False``)
``foxglove.CompressedImage``  ``KIND_COMPRESSED``    :class:`ImageMsg` (``compressed=True``)
``foxglove.CameraCalibration`` ``KIND_CAMERA_INFO``  :class:`CameraInfoMsg`
``foxglove.FrameTransform``   ``KIND_TF[_STATIC]``   :class:`TransformMsg`
``foxglove.FrameTransforms``  ``KIND_TF[_STATIC]``   one :class:`TransformMsg` per transform
``foxglove.PoseInFrame``      ``KIND_POSE``          :class:`PoseMsg` (``child_frame_id=None``)
``foxglove.Odometry``         ``KIND_ODOMETRY``      :class:`PoseMsg` (child = ``body_frame_id``)
============================  =====================  =========================================

Other schemas are listed by :meth:`FoxgloveMcapReader.topics` as ``KIND_OTHER`` and skipped by
:meth:`FoxgloveMcapReader.read`. ``foxglove.PosesInFrame`` is deliberately among them: it
carries a path (many poses per message), not the pose of a body over time.

Encodings: schema encoding ``protobuf`` with message encoding ``protobuf`` (message classes are
built from the FileDescriptorSet embedded in the file, so the writer's ``.proto`` copies need not
match ours), and schema encoding ``jsonschema`` with message encoding ``json`` (Foxglove's JSON
mapping: ``bytes`` fields are base64 strings, times are ``{"sec": .., "nsec": ..}``).

Static transforms: Foxglove has no separate static-transform type. A FrameTransform(s) channel
whose topic name contains ``static`` (case-insensitive, e.g. ``/tf_static``) is static
(``KIND_TF_STATIC``, ``TransformMsg.static=True``); every other transform channel is dynamic.

Stamps: ``stamp_ns`` is the message's ``timestamp`` field; when that is absent or zero, the MCAP
log time is used instead. ``log_ns`` is always the MCAP log time.
"""

from __future__ import annotations

import base64
import binascii
import json
import os
import struct
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from google.protobuf.message import DecodeError, Message as ProtoMessage
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Header, Message as McapMessage, Schema
from mcap.stream_reader import StreamReader
from mcap.summary import Summary
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

from lookaround_cli.errors import InputError
from lookaround_cli.geometry.se3 import from_quat_trans
from lookaround_cli.io.messages import (
    KIND_CAMERA_INFO,
    KIND_COMPRESSED,
    KIND_IMAGE,
    KIND_ODOMETRY,
    KIND_OTHER,
    KIND_POSE,
    KIND_TF,
    KIND_TF_STATIC,
    CameraInfoMsg,
    ImageMsg,
    Message,
    PoseMsg,
    TopicInfo,
    TransformMsg,
)

MCAP_MAGIC = b"\x89MCAP0\r\n"

#: Supported schema encoding -> the message encoding it must come with.
SUPPORTED_ENCODINGS = {"protobuf": "protobuf", "jsonschema": "json"}

_SCHEMA_KINDS = {
    "foxglove.RawImage": KIND_IMAGE,
    "foxglove.CompressedImage": KIND_COMPRESSED,
    "foxglove.CameraCalibration": KIND_CAMERA_INFO,
    "foxglove.FrameTransform": KIND_TF,
    "foxglove.FrameTransforms": KIND_TF,
    "foxglove.PoseInFrame": KIND_POSE,
    "foxglove.Odometry": KIND_ODOMETRY,
}

_PEEKED_KINDS = (KIND_IMAGE, KIND_COMPRESSED, KIND_CAMERA_INFO)

_REPAIR_HINT = "repair it with `mcap recover IN.mcap -o FIXED.mcap` (mcap CLI) and ingest the repaired file"

# Errors the mcap library (and the decompressors below it) raise on damaged input.
# OverflowError / MemoryError / OSError (EINVAL on seek): a damaged record length or offset.
_LIBRARY_ERRORS: tuple[type[BaseException], ...] = (McapError, ValueError, struct.error, EOFError, KeyError,
                                                    OverflowError, MemoryError, OSError)
try:  # optional decompressors: their own error types
    import zstandard as _zstd

    _LIBRARY_ERRORS += (_zstd.ZstdError,)
except ImportError:  # pragma: no cover
    pass

Decoded = dict[str, Any]


# ----------------------------------------------------------------------------------------------
# File checks


def is_mcap_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a regular file that starts with the MCAP magic bytes."""
    try:
        with open(path, "rb") as f:
            return f.read(len(MCAP_MAGIC)) == MCAP_MAGIC
    except OSError:
        return False


def _check_mcap_file(path: str | os.PathLike[str]) -> Path:
    """Raise :class:`InputError` unless ``path`` is a readable file starting with the MCAP magic."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file; check the path of the MCAP log")
    if not p.is_file():
        raise InputError(f"{p}: not a file; pass the path of an .mcap file")
    try:
        with open(p, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as e:
        raise InputError(f"{p}: cannot read the file ({e.strerror}); check its permissions") from e
    if head != MCAP_MAGIC:
        raise InputError(f"{p}: not an MCAP file (it does not start with the MCAP magic bytes)")
    return p


def _check_not_truncated(p: Path) -> None:
    """Raise :class:`InputError` when the file does not end with the MCAP magic (footer missing)."""
    size = p.stat().st_size
    with open(p, "rb") as f:
        f.seek(max(0, size - len(MCAP_MAGIC)))
        tail = f.read(len(MCAP_MAGIC))
    if size < 2 * len(MCAP_MAGIC) or tail != MCAP_MAGIC:
        raise InputError(f"{p}: the MCAP file looks truncated (it has no footer, e.g. the recorder was killed); {_REPAIR_HINT}")


def mcap_profile(path: str | os.PathLike[str]) -> str:
    """Profile string from the MCAP header, reading only the start of the file.

    A dispatcher uses it to choose a backend: ``"ros2"`` goes to the rosbags reader, anything else
    (``""``, ``"foxglove"``...) to :class:`FoxgloveMcapReader`.

    Args:
        path: the .mcap file.

    Returns:
        The header's ``profile`` (``""`` when the writer set none).

    Raises:
        InputError: the file is missing, unreadable, not MCAP or has no valid header.
    """
    p = _check_mcap_file(path)
    with open(p, "rb") as f:
        try:
            header = next(StreamReader(f, record_size_limit=1 << 24).records)
        except _LIBRARY_ERRORS + (StopIteration,) as e:
            raise InputError(f"{p}: the MCAP header cannot be read ({e}); the file looks truncated or damaged; {_REPAIR_HINT}") from e
    if not isinstance(header, Header):
        raise InputError(f"{p}: the MCAP file does not start with a header record; {_REPAIR_HINT}")
    return header.profile


# ----------------------------------------------------------------------------------------------
# Field access shared by the protobuf and JSON paths: both are turned into plain dicts where an
# absent key means "field not set" (proto3 default / JSON key missing).


def _proto_to_dict(msg: ProtoMessage) -> Decoded:
    """Set fields of a protobuf message as a dict (nested messages as dicts, bytes kept as bytes)."""
    out: Decoded = {}
    for fd, value in msg.ListFields():
        if fd.message_type is None:
            out[fd.name] = list(value) if fd.is_repeated else value
        elif fd.is_repeated:
            out[fd.name] = [_proto_to_dict(v) for v in value]
        else:
            out[fd.name] = _proto_to_dict(value)
    return out


def _stamp_ns(d: Decoded, log_ns: int) -> int:
    """``timestamp`` field in ns (JSON ``sec/nsec`` or protobuf ``seconds/nanos``); log time if 0."""
    ts = d.get("timestamp") or {}
    sec = ts.get("sec", ts.get("seconds", 0))
    nsec = ts.get("nsec", ts.get("nanos", 0))
    ns = int(sec) * 1_000_000_000 + int(nsec)
    return ns if ns != 0 else log_ns


def _payload(value: Any) -> bytes:
    """A ``bytes`` field: raw bytes (protobuf), base64 string (JSON) or a list of ints."""
    if value is None:
        return b""
    if isinstance(value, str):
        return base64.b64decode(value, validate=True)
    return bytes(value)


def _transform(translation: Decoded | None, rotation: Decoded | None) -> np.ndarray:
    """(4, 4) transform from ``{x, y, z}`` and ``{x, y, z, w}``; a missing rotation is identity.

    Raises:
        ValueError: zero-norm or non-finite quaternion.
    """
    t = translation or {}
    xyz = [float(t.get(k, 0.0)) for k in "xyz"]
    if rotation is None:
        quat = [0.0, 0.0, 0.0, 1.0]
    else:
        quat = [float(rotation.get(k, 0.0)) for k in "xyzw"]
    if not all(np.isfinite(xyz)):
        raise ValueError(f"non-finite translation {xyz}")
    return from_quat_trans(np.array(quat), np.array(xyz))


# ----------------------------------------------------------------------------------------------
# Converters: decoded dict -> normalised messages


@dataclass
class _Ctx:
    """Where a message comes from (for conversion and error messages)."""

    topic: str
    log_ns: int
    static: bool


def _raw_image(d: Decoded, c: _Ctx) -> list[Message]:
    data = _payload(d.get("data"))
    width, height, step = int(d.get("width", 0)), int(d.get("height", 0)), int(d.get("step", 0))
    if step == 0 and height > 0 and len(data) % height == 0:
        step = len(data) // height  # some writers leave step unset for unpadded rows
    return [
        ImageMsg(topic=c.topic, stamp_ns=_stamp_ns(d, c.log_ns), log_ns=c.log_ns, frame_id=d.get("frame_id", ""),
                 compressed=False, encoding=d.get("encoding", ""), data=data, width=width, height=height,
                 step=step, is_bigendian=False)
    ]


def _compressed_image(d: Decoded, c: _Ctx) -> list[Message]:
    return [
        ImageMsg(topic=c.topic, stamp_ns=_stamp_ns(d, c.log_ns), log_ns=c.log_ns, frame_id=d.get("frame_id", ""),
                 compressed=True, encoding=d.get("format", ""), data=_payload(d.get("data")))
    ]


def _calibration(d: Decoded, c: _Ctx) -> list[Message]:
    K = [float(v) for v in d.get("K", [])]
    if len(K) != 9:
        raise ValueError(f"K has {len(K)} values, expected 9 (row-major 3x3)")
    return [
        CameraInfoMsg(topic=c.topic, stamp_ns=_stamp_ns(d, c.log_ns), log_ns=c.log_ns, frame_id=d.get("frame_id", ""),
                      width=int(d.get("width", 0)), height=int(d.get("height", 0)), K=K,
                      D=[float(v) for v in d.get("D", [])], distortion_model=d.get("distortion_model", ""))
    ]


def _frame_transform(d: Decoded, c: _Ctx) -> list[Message]:
    # Early Foxglove JSON schemas nested translation/rotation under "transform".
    src = d.get("transform", d)
    return [
        TransformMsg(stamp_ns=_stamp_ns(d, c.log_ns), log_ns=c.log_ns, parent=d.get("parent_frame_id", ""),
                     child=d.get("child_frame_id", ""), T=_transform(src.get("translation"), src.get("rotation")),
                     static=c.static, topic=c.topic)
    ]


def _frame_transforms(d: Decoded, c: _Ctx) -> list[Message]:
    out: list[Message] = []
    for t in d.get("transforms", []):
        out.extend(_frame_transform(t, c))
    return out


def _pose_msg(d: Decoded, c: _Ctx, child: str | None) -> PoseMsg:
    pose = d.get("pose") or {}
    return PoseMsg(topic=c.topic, stamp_ns=_stamp_ns(d, c.log_ns), log_ns=c.log_ns, frame_id=d.get("frame_id", ""),
                   child_frame_id=child, T=_transform(pose.get("position"), pose.get("orientation")))


def _pose_in_frame(d: Decoded, c: _Ctx) -> list[Message]:
    return [_pose_msg(d, c, None)]


def _odometry(d: Decoded, c: _Ctx) -> list[Message]:
    return [_pose_msg(d, c, d.get("body_frame_id") or None)]


_CONVERTERS: dict[str, Callable[[Decoded, _Ctx], list[Message]]] = {
    "foxglove.RawImage": _raw_image,
    "foxglove.CompressedImage": _compressed_image,
    "foxglove.CameraCalibration": _calibration,
    "foxglove.FrameTransform": _frame_transform,
    "foxglove.FrameTransforms": _frame_transforms,
    "foxglove.PoseInFrame": _pose_in_frame,
    "foxglove.Odometry": _odometry,
}


def is_static_topic(topic: str) -> bool:
    """Static-transform rule: a transform topic is static when its name contains ``static``."""
    return "static" in topic.lower()


def _kind(topic: str, schema_name: str) -> str:
    kind = _SCHEMA_KINDS.get(schema_name, KIND_OTHER)
    if kind == KIND_TF and is_static_topic(topic):
        return KIND_TF_STATIC
    return kind


# ----------------------------------------------------------------------------------------------
# The reader


@dataclass
class _ChannelStats:
    """Per-channel facts from one linear scan (files without usable summary statistics)."""

    count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    first: McapMessage | None = None  # the message with the smallest log time


@dataclass
class _Scan:
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    stats: dict[int, _ChannelStats] = field(default_factory=dict)
    in_log_time_order: bool = True  # messages appear in the file in non-decreasing log time


class FoxgloveMcapReader:
    """:class:`~lookaround_cli.io.messages.LogReader` for Foxglove-schema MCAP files.

    Uses the summary section (statistics, chunk indexes) when the file has one, so ``topics()``
    reads only a couple of chunks per channel; otherwise it scans the file once and caches what it
    learnt. ``read()`` streams in log-time order through the chunk indexes with memory bounded by a
    few chunks. Files without chunk indexes are streamed in file order when that order is already
    by log time, and sorted in memory (by the mcap library) otherwise.

    Args:
        path: the .mcap file.

    Raises:
        InputError: missing/unreadable file, not an MCAP file, or a truncated/damaged file.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = _check_mcap_file(path)
        _check_not_truncated(self.path)
        self._file = open(self.path, "rb")
        self._decoder_factory = ProtobufDecoderFactory()
        self._decoders: dict[int, Callable[[bytes], Decoded]] = {}
        self._scan: _Scan | None = None
        try:
            # Used by topics(); read() opens its own handle so a paused stream never shares a position.
            self._reader = SeekingReader(self._file, validate_crcs=True)
            self.header: Header = self._reader.get_header()
            self._summary: Summary | None = self._reader.get_summary()
        except _LIBRARY_ERRORS as e:
            self._file.close()
            raise self._damaged(e) from e

    # -- context manager / LogReader boilerplate ---------------------------------------------

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    def __enter__(self) -> "FoxgloveMcapReader":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def profile(self) -> str:
        """The MCAP header profile (``""``, ``"foxglove"``...)."""
        return self.header.profile

    @property
    def description(self) -> str:
        """``"Foxglove MCAP (protobuf)"``, ``"... (json)"`` or ``"... (protobuf + json)"``."""
        schemas, channels = self._schemas_channels()
        names = {"protobuf": "protobuf", "jsonschema": "json"}
        used = sorted({names[schemas[c.schema_id].encoding] for c in channels.values()
                       if c.schema_id in schemas and schemas[c.schema_id].encoding in names})
        return f"Foxglove MCAP ({' + '.join(used)})" if used else "Foxglove MCAP"

    # -- errors ----------------------------------------------------------------------------

    def _damaged(self, e: BaseException) -> InputError:
        return InputError(f"{self.path}: the MCAP file looks truncated or damaged ({type(e).__name__}: {e}); {_REPAIR_HINT}")

    def _guarded(self, it: Iterator[Any]) -> Iterator[Any]:
        """Re-raise the mcap library's errors on damaged data as :class:`InputError`."""
        while True:
            try:
                item = next(it)
            except StopIteration:
                return
            except _LIBRARY_ERRORS as e:
                raise self._damaged(e) from e
            yield item

    # -- file structure ----------------------------------------------------------------------

    def _has_chunk_indexes(self) -> bool:
        return self._summary is not None and bool(self._summary.chunk_indexes) and bool(self._summary.channels)

    def _summary_is_enough(self) -> bool:
        """Whether counts and spans can come from the summary without a full scan."""
        return self._has_chunk_indexes() and self._summary.statistics is not None  # type: ignore[union-attr]

    def _schemas_channels(self) -> tuple[dict[int, Schema], dict[int, Channel]]:
        if self._summary is not None and self._summary.channels:
            return self._summary.schemas, self._summary.channels
        scan = self._scan_file()
        return scan.schemas, scan.channels

    def _scan_file(self) -> _Scan:
        """One linear pass over all records (cached): channels, counts, spans, first messages."""
        if self._scan is not None:
            return self._scan
        scan = _Scan()
        last_log = -1
        with open(self.path, "rb") as f:
            for rec in self._guarded(iter(StreamReader(f, validate_crcs=True).records)):
                if isinstance(rec, Schema):
                    scan.schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    scan.channels[rec.id] = rec
                elif isinstance(rec, McapMessage):
                    st = scan.stats.setdefault(rec.channel_id, _ChannelStats())
                    st.count += 1
                    if st.start_ns is None or rec.log_time < st.start_ns:
                        st.start_ns, st.first = rec.log_time, rec
                    if st.end_ns is None or rec.log_time > st.end_ns:
                        st.end_ns = rec.log_time
                    if rec.log_time < last_log:
                        scan.in_log_time_order = False
                    last_log = max(last_log, rec.log_time)
        self._scan = scan
        return scan

    # -- decoding ----------------------------------------------------------------------------

    def _unsupported(self, channel: Channel, schema: Schema | None) -> str | None:
        """Why a channel cannot be decoded, or None when it can."""
        if schema is None:
            return "has no schema (schemaless channels are not supported)"
        want = SUPPORTED_ENCODINGS.get(schema.encoding)
        if want is None:
            hint = "; a ROS 2 MCAP needs the `ros2` profile in its header to be read as a ROS 2 bag" if schema.encoding.startswith("ros2") else ""
            return (f"uses schema encoding {schema.encoding!r}, which is unsupported (this reader reads Foxglove "
                    f"schemas encoded as protobuf or JSON){hint}")
        if channel.message_encoding != want:
            return f"pairs schema encoding {schema.encoding!r} with message encoding {channel.message_encoding!r}; expected {want!r}"
        return None

    def _decoder(self, channel: Channel, schema: Schema) -> Callable[[bytes], Decoded]:
        dec = self._decoders.get(channel.id)
        if dec is None:
            if schema.encoding == "protobuf":
                try:
                    proto = self._decoder_factory.decoder_for(channel.message_encoding, schema)
                except Exception as e:  # malformed FileDescriptorSet
                    raise InputError(f"{self.path}: channel {channel.topic}: its protobuf schema {schema.name} "
                                     f"cannot be loaded ({e}); the file was written with a broken schema") from e
                assert proto is not None  # encodings were checked by _unsupported

                def dec(data: bytes, _p: Callable[[bytes], Any] = proto) -> Decoded:
                    return _proto_to_dict(_p(data))
            else:
                dec = json.loads
            self._decoders[channel.id] = dec
        return dec

    def _convert(self, schema: Schema, channel: Channel, msg: McapMessage) -> list[Message]:
        """Decode one MCAP message and convert it to normalised messages."""
        ctx = _Ctx(channel.topic, msg.log_time, is_static_topic(channel.topic))
        try:
            d = self._decoder(channel, schema)(msg.data)
            if not isinstance(d, dict):
                raise ValueError("the JSON message is not an object")
            return _CONVERTERS[schema.name](d, ctx)
        except InputError:
            raise
        except (DecodeError, ValueError, TypeError, AttributeError, binascii.Error) as e:
            raise InputError(f"{self.path}: channel {channel.topic}: message at log time {msg.log_time} ns is not a "
                             f"valid {schema.name} ({e}); fix the writer or drop this topic") from e

    # -- LogReader ---------------------------------------------------------------------------

    def topics(self) -> list[TopicInfo]:
        """All topics with counts, log-time spans and, for image/calibration topics, the encoding
        (or format), frame id and size of their first message.

        Channels sharing a topic name are reported as one topic (the first channel's schema).
        """
        schemas, channels = self._schemas_channels()
        by_topic: dict[str, list[Channel]] = {}
        for ch in sorted(channels.values(), key=lambda c: c.id):
            by_topic.setdefault(ch.topic, []).append(ch)
        return [self._topic_info(self._reader, topic, chans, schemas) for topic, chans in by_topic.items()]

    def _topic_info(self, reader: SeekingReader, topic: str, chans: list[Channel],
                    schemas: dict[int, Schema]) -> TopicInfo:
        schema = schemas.get(chans[0].schema_id)
        schema_name = schema.name if schema is not None else ""
        info = TopicInfo(name=topic, msgtype=schema_name, kind=_kind(topic, schema_name), count=0)
        first: McapMessage | None = None
        if self._summary_is_enough():
            assert self._summary is not None and self._summary.statistics is not None
            counts = self._summary.statistics.channel_message_counts
            info.count = sum(counts.get(c.id, 0) for c in chans)
            if info.count > 0:
                first, info.start_ns, info.end_ns = self._first_and_span(reader, topic)
        else:
            for st in (self._scan_file().stats.get(c.id) for c in chans):
                if st is None or st.count == 0:
                    continue
                # a counted channel has its span and first message (set with its first message)
                assert st.start_ns is not None and st.end_ns is not None and st.first is not None
                info.count += st.count
                info.start_ns = st.start_ns if info.start_ns is None else min(info.start_ns, st.start_ns)
                info.end_ns = st.end_ns if info.end_ns is None else max(info.end_ns, st.end_ns)
                if first is None or st.first.log_time < first.log_time:
                    first = st.first
        if first is not None and info.kind in _PEEKED_KINDS and schema is not None \
                and self._unsupported(chans[0], schema) is None:
            self._peek(info, schema, chans[0], first)
        return info

    def _first_and_span(self, reader: SeekingReader, topic: str) -> tuple[McapMessage | None, int | None, int | None]:
        """First message and log-time span of a topic via the chunk indexes (a few chunks read)."""
        first = next(self._guarded(reader.iter_messages(topics=[topic], log_time_order=True)), None)
        last = next(self._guarded(reader.iter_messages(topics=[topic], log_time_order=True, reverse=True)), None)
        if first is None or last is None:
            return None, None, None
        return first[2], first[2].log_time, last[2].log_time

    def _peek(self, info: TopicInfo, schema: Schema, channel: Channel, msg: McapMessage) -> None:
        """Fill encoding, frame id and size of ``info`` from its first message."""
        converted = self._convert(schema, channel, msg)
        if not converted:
            return
        m = converted[0]
        info.frame_id = m.frame_id  # type: ignore[union-attr]
        if isinstance(m, ImageMsg):
            info.encoding = m.encoding
            if not m.compressed:
                info.width, info.height = m.width, m.height
        elif isinstance(m, CameraInfoMsg):
            info.width, info.height = m.width, m.height

    def read(self, topics: Collection[str]) -> Iterator[Message]:
        """Stream the messages of ``topics`` in log-time order as normalised messages.

        Channels with schemas this reader does not convert are skipped; a FrameTransforms message
        yields one :class:`TransformMsg` per transform.

        Args:
            topics: topic names to read.

        Raises:
            InputError: a topic is not in the file, a requested channel's encoding is unsupported,
                a message cannot be decoded, or the file is damaged.
        """
        schemas, channels = self._schemas_channels()
        wanted = set(topics)
        present = sorted({c.topic for c in channels.values()})
        missing = wanted.difference(present)
        if missing:
            shown = ", ".join(present[:20]) + (" ..." if len(present) > 20 else "")
            raise InputError(f"{self.path}: no channel named {', '.join(sorted(missing))}; "
                             f"pick topics among: {shown or '(none)'}")
        readable: set[str] = set()
        for ch in channels.values():
            if ch.topic not in wanted:
                continue
            schema = schemas.get(ch.schema_id)
            if schema is None or schema.name not in _CONVERTERS:
                continue
            why = self._unsupported(ch, schema)
            if why is not None:
                raise InputError(f"{self.path}: channel {ch.topic} ({schema.name}) {why}")
            readable.add(ch.topic)
        return self._read_topics(readable) if readable else iter(())

    def _read_topics(self, topics: set[str]) -> Iterator[Message]:
        # Without chunk indexes the library can only sort in memory; avoid that when the file is
        # already in log-time order (learnt from the cached scan).
        by_log_time = self._has_chunk_indexes() or not self._scan_file().in_log_time_order
        with open(self.path, "rb") as f:
            reader = SeekingReader(f, validate_crcs=True)
            for schema, channel, msg in self._guarded(reader.iter_messages(topics=topics, log_time_order=by_log_time)):
                if schema is None or schema.name not in _CONVERTERS:
                    continue
                yield from self._convert(schema, channel, msg)
