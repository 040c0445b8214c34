"""The canonical dataset folder (see DESIGN.md "Dataset").

Layout::

    dataset.json      format, version, cameras, depth encoding, source, frame count, tool version
    frames.jsonl      one JSON object per frame
    rgb/NNNNNN.jpg|png
    depth/NNNNNN.png  uint16 millimetres, 0 = invalid
    annotations/      optional COCO JSON ground truth

In memory, colour is (H, W, 3) uint8 RGB and depth is (H, W) float32 metres with **0 = invalid**
(NaN and negative values are mapped to 0 on write and never appear on read).

Writing goes to a hidden temporary folder beside the target that is renamed into place by
:meth:`DatasetWriter.close`; a crash never leaves a folder with a ``dataset.json`` that is not
complete.
"""

from __future__ import annotations

import datetime as _dt
import functools
import json
import os
import shutil
from collections import deque
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from lookaround_cli import __version__
from lookaround_cli.errors import InputError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io.atomic import write_json_atomic
from lookaround_cli.io.coco import read_json

FORMAT_NAME = "lookaround-dataset"
FORMAT_VERSION = 1
DEPTH_SCALE_MM = 1000.0  # stored value = metres * 1000
MAX_DEPTH_M = 65.535


@dataclass(frozen=True)
class FrameRecord:
    """Metadata of one frame (one line of ``frames.jsonl``).

    Attributes:
        index: position in the dataset (0-based).
        id: frame id string, unique in the dataset.
        stamp_ns: timestamp (integer nanoseconds).
        camera: key into the dataset's cameras.
        episode: episode name (a recording / sequence).
        rgb: colour image path relative to the dataset root.
        depth: depth image path relative to the dataset root.
        T_world_cam: (4, 4) camera-to-world transform (OpenCV optical camera frame, world z up).
        extra: any further keys of the line (e.g. source topic stamps).
    """

    index: int
    id: str
    stamp_ns: int
    camera: str
    episode: str
    rgb: str
    depth: str
    T_world_cam: np.ndarray
    extra: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        d = {
            "id": self.id, "stamp_ns": int(self.stamp_ns), "camera": self.camera, "episode": self.episode,
            "rgb": self.rgb, "depth": self.depth,
            "T_world_cam": [float(x) for x in np.asarray(self.T_world_cam, dtype=np.float64).reshape(-1)],
        }
        d.update(self.extra)
        return d


@dataclass
class Frame:
    """One loaded frame.

    Attributes:
        record: its metadata.
        rgb: (H, W, 3) uint8 RGB.
        depth: (H, W) float32 metres, 0 = invalid.
        intrinsics: the camera's intrinsics.
    """

    record: FrameRecord
    rgb: np.ndarray | None
    depth: np.ndarray | None
    intrinsics: Intrinsics

    @property
    def T_world_cam(self) -> np.ndarray:
        return self.record.T_world_cam

    @property
    def stamp_ns(self) -> int:
        return self.record.stamp_ns

    @property
    def episode(self) -> str:
        return self.record.episode

    @property
    def index(self) -> int:
        return self.record.index


def encode_depth_png(depth_m: np.ndarray, level: int = 1) -> bytes:
    """Encode (H, W) float metres as 16-bit PNG millimetres (invalid/out of range -> 0).

    Args:
        depth_m: (H, W) depth in metres.
        level: zlib level 0-9. The PNG "sub" filter with level 1 is about 1.5x faster than
            OpenCV's default and smaller; level 0 stores uncompressed (about 4-7x faster to write
            and 3-4x faster to read, 2.6-8x larger; see ``benchmarks/results/ingest_ros1.md``).
    """
    return _png16(_metres_to_mm(depth_m), level)


def encode_depth_png_mm(depth_mm: np.ndarray, level: int = 1) -> bytes:
    """Encode (H, W) uint16 millimetres (a ``16UC1`` depth message's values) as the dataset's PNG.

    The bytes are those of :func:`encode_depth_png` of ``depth_mm * 1e-3`` (float32 metres, as
    the message decoder gives them), without the round trip through float: values map through a
    table made by that very conversion, which is the identity for every value on IEEE machines.
    """
    mm = np.asarray(depth_mm)
    if mm.dtype != np.uint16:
        raise ValueError(f"depth_mm must be uint16, got {mm.dtype}")
    lut = _mm_roundtrip_table()
    return _png16(mm if lut is None else np.take(lut, mm), level)


def _metres_to_mm(depth_m: np.ndarray) -> np.ndarray:
    d = np.asarray(depth_m, dtype=np.float32)
    return np.rint(np.where(np.isfinite(d) & (d > 0) & (d <= MAX_DEPTH_M), d, 0) * DEPTH_SCALE_MM).astype(np.uint16)


@functools.lru_cache(maxsize=1)
def _mm_roundtrip_table() -> np.ndarray | None:
    """uint16 mm -> what :func:`_metres_to_mm` makes of ``mm * float32(1e-3)``; None when identity."""
    v = np.arange(2**16, dtype=np.uint16)
    lut = _metres_to_mm(v.astype(np.float32) * np.float32(1e-3))
    return None if np.array_equal(lut, v) else lut


def _png16(mm: np.ndarray, level: int) -> bytes:
    params = [cv2.IMWRITE_PNG_COMPRESSION, int(level),
              cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE if level == 0 else cv2.IMWRITE_PNG_FILTER_SUB]
    ok, buf = cv2.imencode(".png", mm, params)
    if not ok:
        raise RuntimeError("PNG encoding of depth failed")
    return buf.tobytes()


def decode_depth_png(path: Path | str, scale: float = DEPTH_SCALE_MM) -> np.ndarray:
    """Read a 16-bit PNG depth image into (H, W) float32 metres (0 = invalid)."""
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise InputError(f"{path}: cannot read depth image")
    if raw.ndim != 2 or raw.dtype != np.uint16:
        raise InputError(f"{path}: depth must be a single-channel 16-bit PNG, got {raw.dtype} {raw.shape}")
    return raw.astype(np.float32) / np.float32(scale)


def read_rgb(path: Path | str) -> np.ndarray:
    """Read a colour image file as (H, W, 3) uint8 RGB."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InputError(f"{path}: cannot read colour image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


class Dataset:
    """Read access to a canonical dataset folder.

    Args:
        root: the dataset folder (containing ``dataset.json``).

    Raises:
        InputError: if the folder is not a complete dataset.
    """

    def __init__(self, root: Path | str) -> None:
        # Absolute: paths derived from the root (labels/, detections/...) must not depend on the
        # working directory, nor be joined to the root twice by code that resolves relative paths
        # against the dataset.
        self.root = Path(root).absolute()
        meta_path = self.root / "dataset.json"
        if not meta_path.is_file():
            hint = " (an interrupted write? rerun ingest)" if (self.root / "frames.jsonl").exists() else ""
            raise InputError(f"{self.root}: not a lookaround dataset, dataset.json missing{hint}")
        self.meta: dict[str, Any] = read_json(meta_path, "dataset file")
        if self.meta.get("format") != FORMAT_NAME:
            raise InputError(f"{meta_path}: format is {self.meta.get('format')!r}, expected {FORMAT_NAME!r}")
        if int(self.meta.get("version", 0)) > FORMAT_VERSION:
            raise InputError(f"{meta_path}: dataset version {self.meta['version']} is newer than this tool supports; upgrade lookaround")
        self.cameras: dict[str, Intrinsics] = {k: Intrinsics.from_dict(v) for k, v in self.meta["cameras"].items()}
        self.depth_scale = float(self.meta.get("depth", {}).get("scale", DEPTH_SCALE_MM))
        self.records: list[FrameRecord] = list(self._read_records())
        if len(self.records) != int(self.meta.get("frame_count", len(self.records))):
            raise InputError(f"{self.root}: frames.jsonl has {len(self.records)} frames, dataset.json says {self.meta['frame_count']}")

    def _read_records(self) -> Iterator[FrameRecord]:
        path = self.root / "frames.jsonl"
        keys = {"id", "stamp_ns", "camera", "episode", "rgb", "depth", "T_world_cam"}
        with open(path) as f:
            for i, line in enumerate(f):
                if not line.strip():
                    continue
                try:
                    d = json.loads(line)
                    yield FrameRecord(
                        index=i, id=str(d["id"]), stamp_ns=int(d["stamp_ns"]), camera=str(d["camera"]),
                        episode=str(d["episode"]), rgb=d["rgb"], depth=d["depth"],
                        T_world_cam=np.asarray(d["T_world_cam"], dtype=np.float64).reshape(4, 4),
                        extra={k: v for k, v in d.items() if k not in keys},
                    )
                except (KeyError, ValueError, json.JSONDecodeError) as e:
                    raise InputError(f"{path}:{i + 1}: bad frame line ({e})") from None

    def __len__(self) -> int:
        return len(self.records)

    @property
    def episodes(self) -> list[str]:
        """Episode names in order of first appearance."""
        return list(dict.fromkeys(r.episode for r in self.records))

    def intrinsics(self, index: int) -> Intrinsics:
        return self.cameras[self.records[index].camera]

    def load_rgb(self, index: int) -> np.ndarray:
        """(H, W, 3) uint8 RGB of frame ``index``."""
        return read_rgb(self.root / self.records[index].rgb)

    def load_depth(self, index: int) -> np.ndarray:
        """(H, W) float32 depth in metres (0 = invalid) of frame ``index``."""
        return decode_depth_png(self.root / self.records[index].depth, self.depth_scale)

    def __getitem__(self, index: int) -> Frame:
        if index < 0:
            index += len(self)
        rec = self.records[index]
        return Frame(rec, self.load_rgb(index), self.load_depth(index), self.cameras[rec.camera])

    def __iter__(self) -> Iterator[Frame]:
        return self.iter_frames()

    def iter_frames(self, rgb: bool = True, depth: bool = True, indices: Sequence[int] | None = None) -> Iterator[Frame]:
        """Stream frames in order, loading only what is asked for."""
        for i in indices if indices is not None else range(len(self)):
            rec = self.records[i]
            yield Frame(rec, self.load_rgb(i) if rgb else None, self.load_depth(i) if depth else None, self.cameras[rec.camera])

    def poses(self) -> np.ndarray:
        """(N, 4, 4) all ``T_world_cam``."""
        return np.stack([r.T_world_cam for r in self.records]) if self.records else np.zeros((0, 4, 4))

    def stamps_ns(self) -> np.ndarray:
        """(N,) int64 stamps."""
        return np.array([r.stamp_ns for r in self.records], dtype=np.int64)

    def annotation_path(self, name: str = "ground_truth") -> Path:
        """Path of a COCO ground-truth file under ``annotations/``."""
        return self.root / "annotations" / f"{name}.json"


def prepare_output(out: Path | str, overwrite: bool) -> Path:
    """Check the output folder may be written (see ``io/output_dir.py``).

    Raises:
        OutputExistsError: if ``out`` exists and is not empty and ``overwrite`` is false, or if it
            is not a lookaround dataset (``overwrite`` replaces only a dataset).
    """
    from lookaround_cli.io.output_dir import prepare_output_dir

    return prepare_output_dir(out, overwrite, ("dataset",))


def _remove_stale_partials(root: Path) -> None:
    """Delete temporary folders left by killed writers of ``root`` (their process no longer exists)."""
    for p in root.parent.glob(f".{root.name}.partial-*"):
        try:
            pid = int(p.name.rsplit("-", 1)[1])
            os.kill(pid, 0)
        except ProcessLookupError:
            shutil.rmtree(p, ignore_errors=True)
        except (ValueError, PermissionError):
            continue


class DatasetWriter:
    """Stream frames into a new canonical dataset.

    Use as a context manager: on normal exit the dataset is finalised and moved into place; on an
    exception the temporary folder is removed and nothing at ``root`` changes.

    Args:
        root: target folder.
        overwrite: replace an existing dataset at ``root``.
        rgb_format: ``"jpg"`` or ``"png"`` for colour images re-encoded by the writer.
        jpeg_quality: JPEG quality (0-100).
        source: free-form description of where the data came from (files, topics, pose source).
    """

    def __init__(self, root: Path | str, overwrite: bool = False, rgb_format: str = "jpg",
                 jpeg_quality: int = 95, source: dict | None = None) -> None:
        self.root = prepare_output(root, overwrite)
        if rgb_format not in ("jpg", "png"):
            raise ValueError(f"rgb_format must be jpg or png, got {rgb_format!r}")
        self.overwrite = overwrite
        self.rgb_format = rgb_format
        self.jpeg_quality = int(jpeg_quality)
        self.source = dict(source or {})
        self.cameras: dict[str, Intrinsics] = {}
        self.count = 0
        self.extra_meta: dict[str, Any] = {}
        self._ids: set[str] = set()
        self.tmp = self.root.parent / f".{self.root.name}.partial-{os.getpid()}"
        _remove_stale_partials(self.root)
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        (self.tmp / "rgb").mkdir(parents=True)
        (self.tmp / "depth").mkdir()
        self._frames = open(self.tmp / "frames.jsonl", "w")
        self._closed = False
        # Image files are written by two I/O threads (file creation dominates on slow disks);
        # at most _MAX_PENDING writes are in flight, errors surface at the next call or at close().
        self._io = ThreadPoolExecutor(max_workers=2, thread_name_prefix="dataset-io")
        self._pending: deque[Future] = deque()

    _MAX_PENDING = 16

    def _write_file(self, rel: str, data: bytes) -> None:
        self._pending.append(self._io.submit((self.tmp / rel).write_bytes, data))
        while len(self._pending) > self._MAX_PENDING or (self._pending and self._pending[0].done()):
            self._pending.popleft().result()

    def _drain_io(self) -> None:
        while self._pending:
            self._pending.popleft().result()

    def __enter__(self) -> "DatasetWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def add_camera(self, name: str, intr: Intrinsics) -> str:
        """Register (or check) a camera; returns its name.

        Raises:
            InputError: if a camera of that name was registered with other intrinsics.
        """
        intr.validate(f"camera {name}")
        old = self.cameras.get(name)
        if old is not None and old != intr:
            raise InputError(f"camera {name}: intrinsics changed during the recording ({old} -> {intr}); split the input")
        self.cameras[name] = intr
        return name

    def add_frame(self, *, rgb: np.ndarray | None = None, rgb_encoded: tuple[bytes, str] | None = None,
                  depth_m: np.ndarray | None = None, depth_png: bytes | None = None,
                  T_world_cam: np.ndarray, stamp_ns: int, camera: str, episode: str,
                  frame_id: str | None = None, extra: dict | None = None) -> FrameRecord:
        """Append one frame.

        Args:
            rgb: (H, W, 3) uint8 RGB, re-encoded with ``rgb_format``; or
            rgb_encoded: ``(bytes, ext)`` already-encoded JPEG/PNG written as is (ext ``jpg``/``png``).
            depth_m: (H, W) float depth in metres (0/NaN = invalid); or
            depth_png: an already-encoded 16-bit millimetre PNG.
            T_world_cam: (4, 4) camera-to-world transform.
            stamp_ns: stamp in integer nanoseconds.
            camera: a name registered with :meth:`add_camera`.
            episode: episode name.
            frame_id: unique id (default: zero-padded index).
            extra: further JSON-serialisable keys for the frame line.

        Returns:
            The written record.
        """
        if camera not in self.cameras:
            raise ValueError(f"camera {camera!r} not registered")
        T = np.asarray(T_world_cam, dtype=np.float64).reshape(4, 4)
        if not np.all(np.isfinite(T)):
            raise ValueError("T_world_cam is not finite")
        idx = self.count
        fid = frame_id if frame_id is not None else f"{idx:06d}"
        if fid in self._ids:
            raise ValueError(f"duplicate frame id {fid}")
        intr = self.cameras[camera]
        if rgb_encoded is not None:
            data, ext = rgb_encoded
            ext = "jpg" if ext.lower() in ("jpg", "jpeg") else ext.lower()
        elif rgb is not None:
            if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
                raise ValueError(f"rgb must be HxWx3 uint8, got {rgb.dtype} {rgb.shape}")
            if rgb.shape[:2] != (intr.height, intr.width):
                raise ValueError(f"rgb size {rgb.shape[1]}x{rgb.shape[0]} != camera {intr.width}x{intr.height}")
            ext = self.rgb_format
            params = [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality] if ext == "jpg" else [cv2.IMWRITE_PNG_COMPRESSION, 1]
            ok, buf = cv2.imencode(f".{ext}", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), params)
            if not ok:
                raise RuntimeError("colour encoding failed")
            data = buf.tobytes()
        else:
            raise ValueError("add_frame needs rgb or rgb_encoded")
        if depth_png is None:
            if depth_m is None:
                raise ValueError("add_frame needs depth_m or depth_png")
            if depth_m.shape != (intr.height, intr.width):
                raise ValueError(f"depth size {depth_m.shape[1]}x{depth_m.shape[0]} != camera {intr.width}x{intr.height}")
            depth_png = encode_depth_png(depth_m)
        rgb_rel = f"rgb/{idx:06d}.{ext}"
        depth_rel = f"depth/{idx:06d}.png"
        self._write_file(rgb_rel, data)
        self._write_file(depth_rel, depth_png)
        rec = FrameRecord(idx, fid, int(stamp_ns), camera, episode, rgb_rel, depth_rel, T, dict(extra or {}))
        self._frames.write(json.dumps(rec.to_json()) + "\n")
        self._ids.add(fid)
        self.count += 1
        return rec

    def iter_written(self) -> Iterator[dict]:
        """The frame lines written so far (as dicts), in order."""
        self._frames.flush()
        self._drain_io()
        with open(self.tmp / "frames.jsonl") as f:
            for line in f:
                yield json.loads(line)

    def write_annotations(self, name: str, coco: dict) -> Path:
        """Write a COCO JSON file under ``annotations/NAME.json``."""
        path = self.tmp / "annotations" / f"{name}.json"
        write_json_atomic(path, coco, indent=None)
        return self.root / "annotations" / f"{name}.json"

    def copy_into(self, rel: str, src: Path | str) -> None:
        """Copy an auxiliary file into the dataset at relative path ``rel``."""
        dst = self.tmp / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dst)

    def close(self) -> Path:
        """Finalise: write ``dataset.json`` and move the folder into place.

        Raises:
            InputError: if no frame was written.
        """
        if self._closed:
            return self.root
        self._frames.close()
        try:
            self._drain_io()
        except BaseException:
            self.abort()
            raise
        self._io.shutdown()
        if self.count == 0:
            self.abort()
            raise InputError("no frames to write: every frame was dropped (see the reasons above)")
        meta = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "cameras": {k: v.to_dict() for k, v in self.cameras.items()},
            "depth": {"encoding": "png16", "units": "mm", "scale": DEPTH_SCALE_MM, "invalid": 0},
            "frame_count": self.count,
            "source": self.source,
            "created_by": f"lookaround {__version__}",
            "created_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        }
        meta.update(self.extra_meta)
        write_json_atomic(self.tmp / "dataset.json", meta)
        if self.root.exists():
            old = self.root.parent / f".{self.root.name}.old-{os.getpid()}"
            os.replace(self.root, old)
            os.replace(self.tmp, self.root)
            shutil.rmtree(old, ignore_errors=True)
        else:
            self.root.parent.mkdir(parents=True, exist_ok=True)
            os.replace(self.tmp, self.root)
        self._closed = True
        return self.root

    def abort(self) -> None:
        """Remove the temporary folder; the target is left as it was."""
        if not self._frames.closed:
            self._frames.close()
        self._io.shutdown(wait=True, cancel_futures=True)
        self._pending.clear()
        shutil.rmtree(self.tmp, ignore_errors=True)
        self._closed = True
