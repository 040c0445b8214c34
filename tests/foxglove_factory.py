"""Write small Foxglove-schema MCAP files for tests, with the mcap library's own writers.

Messages are described once, encoding-neutrally, as dicts with Foxglove field names, ``bytes``
payloads and ``timestamp`` as integer nanoseconds (the ``raw_image``... builders below). They are
then written either as protobuf (``mcap_protobuf.writer.Writer`` with the message classes of
``foxglove_schemas_protobuf``) or as JSON (``mcap.writer.Writer``, schema encoding
``jsonschema``, message encoding ``json``, ``bytes`` base64 encoded, times ``{"sec", "nsec"}``).
"""

from __future__ import annotations

import base64
import json
import os
from collections.abc import Iterable
from typing import Any

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Odometry_pb2 import Odometry
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.writer import Writer as McapWriter
from mcap_protobuf.writer import Writer as ProtobufWriter

Spec = dict[str, Any]
#: (topic, schema name, log time ns, encoding-neutral message)
Record = tuple[str, str, int, Spec]

PROTO_CLASSES = {
    "foxglove.RawImage": RawImage,
    "foxglove.CompressedImage": CompressedImage,
    "foxglove.CameraCalibration": CameraCalibration,
    "foxglove.FrameTransform": FrameTransform,
    "foxglove.FrameTransforms": FrameTransforms,
    "foxglove.PoseInFrame": PoseInFrame,
    "foxglove.PosesInFrame": PosesInFrame,
    "foxglove.Odometry": Odometry,
}

# --- minimal JSON schemas (enough for a reader that dispatches on the schema name) ---------------

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_STR, _INT, _NUM = {"type": "string"}, {"type": "integer"}, {"type": "number"}
_B64 = {"type": "string", "contentEncoding": "base64"}
_TRANSFORM = {"type": "object", "properties": {"timestamp": _TIME, "parent_frame_id": _STR, "child_frame_id": _STR,
                                               "translation": _VEC3, "rotation": _QUAT}}

JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.RawImage": {"timestamp": _TIME, "frame_id": _STR, "width": _INT, "height": _INT, "encoding": _STR,
                          "step": _INT, "data": _B64},
    "foxglove.CompressedImage": {"timestamp": _TIME, "frame_id": _STR, "data": _B64, "format": _STR},
    "foxglove.CameraCalibration": {"timestamp": _TIME, "frame_id": _STR, "width": _INT, "height": _INT,
                                   "distortion_model": _STR, "D": {"type": "array", "items": _NUM},
                                   "K": {"type": "array", "items": _NUM}, "R": {"type": "array", "items": _NUM},
                                   "P": {"type": "array", "items": _NUM}},
    "foxglove.FrameTransform": _TRANSFORM["properties"],
    "foxglove.FrameTransforms": {"transforms": {"type": "array", "items": _TRANSFORM}},
    "foxglove.PoseInFrame": {"timestamp": _TIME, "frame_id": _STR, "pose": _POSE},
    "foxglove.PosesInFrame": {"timestamp": _TIME, "frame_id": _STR, "poses": {"type": "array", "items": _POSE}},
    "foxglove.Odometry": {"timestamp": _TIME, "frame_id": _STR, "body_frame_id": _STR, "pose": _POSE},
}


def json_schema_text(schema_name: str) -> bytes:
    """A minimal JSON schema for a Foxglove schema name, as bytes."""
    return json.dumps({"title": schema_name, "type": "object", "properties": JSON_SCHEMAS[schema_name]}).encode()


# --- encoding-neutral builders -----------------------------------------------------------------


def raw_image(stamp_ns: int, frame_id: str, width: int, height: int, encoding: str, step: int, data: bytes) -> Spec:
    return {"timestamp": stamp_ns, "frame_id": frame_id, "width": width, "height": height, "encoding": encoding,
            "step": step, "data": data}


def compressed_image(stamp_ns: int, frame_id: str, fmt: str, data: bytes) -> Spec:
    return {"timestamp": stamp_ns, "frame_id": frame_id, "format": fmt, "data": data}


def calibration(stamp_ns: int, frame_id: str, width: int, height: int, K: list[float], D: list[float],
                distortion_model: str = "plumb_bob") -> Spec:
    return {"timestamp": stamp_ns, "frame_id": frame_id, "width": width, "height": height,
            "distortion_model": distortion_model, "D": list(D), "K": list(K),
            "R": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], "P": [K[0], K[1], K[2], 0, K[3], K[4], K[5], 0, 0, 0, 1.0, 0]}


def frame_transform(stamp_ns: int, parent: str, child: str, xyz: Iterable[float], quat_xyzw: Iterable[float]) -> Spec:
    return {"timestamp": stamp_ns, "parent_frame_id": parent, "child_frame_id": child,
            "translation": dict(zip("xyz", map(float, xyz))), "rotation": dict(zip("xyzw", map(float, quat_xyzw)))}


def frame_transforms(transforms: list[Spec]) -> Spec:
    return {"transforms": transforms}


def pose_in_frame(stamp_ns: int, frame_id: str, xyz: Iterable[float], quat_xyzw: Iterable[float]) -> Spec:
    return {"timestamp": stamp_ns, "frame_id": frame_id,
            "pose": {"position": dict(zip("xyz", map(float, xyz))),
                     "orientation": dict(zip("xyzw", map(float, quat_xyzw)))}}


# --- encoders ----------------------------------------------------------------------------------


def _to_proto_fields(value: Any, key: str = "") -> Any:
    if key == "timestamp" and isinstance(value, int):
        return {"seconds": value // 1_000_000_000, "nanos": value % 1_000_000_000}
    if isinstance(value, dict):
        return {k: _to_proto_fields(v, k) for k, v in value.items()}
    if isinstance(value, list):
        return [_to_proto_fields(v, key) for v in value]
    return value


def to_json_fields(value: Any, key: str = "") -> Any:
    """Foxglove JSON mapping of an encoding-neutral spec (times as sec/nsec, bytes as base64)."""
    if key == "timestamp" and isinstance(value, int):
        return {"sec": value // 1_000_000_000, "nsec": value % 1_000_000_000}
    if isinstance(value, (bytes, bytearray, memoryview)):
        return base64.b64encode(bytes(value)).decode("ascii")
    if isinstance(value, dict):
        return {k: to_json_fields(v, k) for k, v in value.items()}
    if isinstance(value, list):
        return [to_json_fields(v, key) for v in value]
    return value


def to_proto(schema_name: str, spec: Spec) -> Any:
    """The ``foxglove_schemas_protobuf`` message for an encoding-neutral spec."""
    return PROTO_CLASSES[schema_name](**_to_proto_fields(spec))


def write_protobuf_mcap(path: str | os.PathLike[str], records: Iterable[Record], profile: str = "",
                        chunk_size: int = 1024 * 1024) -> None:
    """Write ``records`` as protobuf Foxglove messages (summary, statistics and indexes included)."""
    with open(path, "wb") as f, ProtobufWriter(f, profile=profile, chunk_size=chunk_size) as w:
        for topic, schema_name, log_ns, spec in records:
            w.write_message(topic, to_proto(schema_name, spec), log_time=log_ns, publish_time=log_ns)


def write_json_mcap(path: str | os.PathLike[str], records: Iterable[Record], profile: str = "foxglove",
                    **writer_options: Any) -> None:
    """Write ``records`` as JSON Foxglove messages.

    Args:
        path: output file.
        records: (topic, schema name, log time ns, spec).
        profile: MCAP header profile.
        **writer_options: passed to ``mcap.writer.Writer`` (``use_chunking``, ``use_statistics``,
            ``chunk_size``...), to produce files without indexes or statistics.
    """
    with open(path, "wb") as f:
        w = McapWriter(f, **writer_options)
        w.start(profile=profile, library="lookaround tests")
        schema_ids: dict[str, int] = {}
        channel_ids: dict[str, int] = {}
        for topic, schema_name, log_ns, spec in records:
            if schema_name not in schema_ids:
                schema_ids[schema_name] = w.register_schema(schema_name, "jsonschema", json_schema_text(schema_name))
            if topic not in channel_ids:
                channel_ids[topic] = w.register_channel(topic, "json", schema_ids[schema_name])
            w.add_message(channel_ids[topic], log_time=log_ns, publish_time=log_ns,
                          data=json.dumps(to_json_fields(spec)).encode())
        w.finish()


def write_mcap(path: str | os.PathLike[str], records: Iterable[Record], encoding: str, profile: str = "") -> None:
    """Write ``records`` with ``encoding`` ``"protobuf"`` or ``"json"``."""
    if encoding == "protobuf":
        write_protobuf_mcap(path, records, profile=profile)
    elif encoding == "json":
        write_json_mcap(path, records, profile=profile)
    else:
        raise ValueError(encoding)


def write_raw_channel_mcap(path: str | os.PathLike[str], topic: str, schema_name: str, schema_encoding: str,
                           message_encoding: str, payloads: list[bytes], profile: str = "") -> None:
    """An MCAP with one channel of arbitrary encodings (e.g. ``ros2msg``/``cdr``, ``flatbuffer``)."""
    with open(path, "wb") as f:
        w = McapWriter(f)
        w.start(profile=profile, library="lookaround tests")
        sid = w.register_schema(schema_name, schema_encoding, b"opaque schema")
        cid = w.register_channel(topic, message_encoding, sid)
        for i, data in enumerate(payloads):
            w.add_message(cid, log_time=1_000 + i, publish_time=1_000 + i, data=data)
        w.finish()
