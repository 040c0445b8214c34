"""Writing a folder input into a dataset (:func:`ingest_folder`): colour copied or re-encoded, depth in millimetres."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io.dataset import DatasetWriter
from lookaround_cli.io.folder.depth import read_depth_file
from lookaround_cli.io.folder.intrinsics import read_folder_intrinsics
from lookaround_cli.io.folder.options import FolderOptions
from lookaround_cli.io.folder.scan import scan_folder
from lookaround_cli.io.ingest_stats import IngestStats


def _read_colour(path: Path) -> tuple[np.ndarray | None, tuple[bytes, str] | None, tuple[int, int]]:
    """(decoded RGB or None, (bytes, ext) to copy or None, (width, height))."""
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise InputError(f"{path}: cannot read colour image")
    h, w = raw.shape[:2]
    ext = path.suffix.lower().lstrip(".")
    if ext in ("jpg", "jpeg", "png") and raw.dtype == np.uint8 and raw.ndim == 3 and raw.shape[2] == 3:
        return None, (path.read_bytes(), ext), (w, h)
    if raw.ndim == 2:
        bgr = cv2.cvtColor(raw, cv2.COLOR_GRAY2BGR)
    elif raw.shape[2] == 4:
        bgr = cv2.cvtColor(raw, cv2.COLOR_BGRA2BGR)
    else:
        bgr = raw
    if bgr.dtype == np.uint16:
        bgr = (bgr // 256).astype(np.uint8)  # the high byte
    elif bgr.dtype != np.uint8:
        raise InputError(f"{path}: colour image of type {bgr.dtype} is not supported; convert to 8-bit PNG/JPEG")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), None, (w, h)


def ingest_folder(path: Path | str, writer: DatasetWriter, opts: FolderOptions | None = None, *, episode: str,
                  stride: int = 1, start: int = 0, end: int | None = None, max_frames: int | None = None,
                  camera: str = "camera", progress: Callable[[int, int], None] | None = None) -> IngestStats:
    """Write the frames of a folder input into a dataset.

    Colour JPEG/PNG (8-bit, 3 channels) is copied as is, other colour files are re-encoded;
    depth is decoded to metres and written as millimetre PNG. Frames without a pose or depth are
    dropped and counted.

    Args:
        path: the input folder.
        writer: an open dataset writer.
        opts: reading options.
        episode: episode name for these frames.
        stride: keep every ``stride``-th frame of the folder.
        start, end: range of folder frame indices (``end`` exclusive; None = all).
        max_frames: stop after writing this many frames.
        camera: camera name in the dataset.
        progress: called with ``(done, total)`` after each considered frame.

    Returns:
        What was written and dropped (``stats.source`` describes the input).

    Raises:
        InputError: on unreadable files, depth not registered to colour (size mismatch), image
            sizes changing within the folder, or the errors of :func:`scan_folder`.
    """
    opts = (opts or FolderOptions()).validate()
    if stride < 1:
        raise InputError(f"stride must be at least 1, got {stride}")
    scan = scan_folder(path, opts)
    frames = scan.frames[start:end:stride]
    stats = IngestStats(source=dict(scan.source))
    writer.source.setdefault("inputs", []).append(scan.source)
    intr: Intrinsics | None = None
    for k, fr in enumerate(frames):
        if max_frames is not None and stats.written >= max_frames:
            break
        if fr.drop_reason is not None or fr.T_world_cam is None or fr.depth_path is None:
            stats.drop(fr.drop_reason or "no pose")
        else:
            rgb, encoded, (w, h) = _read_colour(fr.rgb_path)
            depth = read_depth_file(fr.depth_path, opts, scan.depth_scale)
            if depth.shape != (h, w):
                raise InputError(f"{fr.depth_path}: depth is {depth.shape[1]}x{depth.shape[0]} but colour {fr.rgb_path.name} is "
                                 f"{w}x{h}: depth is not registered to colour; register it first (e.g. ScanNet: "
                                 f"resize colour to the depth size and use intrinsic_depth.txt)")
            if intr is None:
                intr = read_folder_intrinsics(scan.root, opts, w, h)
                writer.add_camera(camera, intr)
            elif (w, h) != (intr.width, intr.height):
                raise InputError(f"{fr.rgb_path}: image size changed to {w}x{h} from {intr.width}x{intr.height}; "
                                 f"split the folder by image size")
            writer.add_frame(rgb=rgb, rgb_encoded=encoded, depth_m=depth, T_world_cam=fr.T_world_cam,
                             stamp_ns=fr.stamp_ns, camera=camera, episode=episode,
                             extra={"source_rgb": fr.rgb_path.name, "source_index": fr.source_index})
            stats.add_frame(fr.stamp_ns, fr.T_world_cam, depth, episode)
        if progress is not None:
            progress(k + 1, len(frames))
    return stats.finish()
