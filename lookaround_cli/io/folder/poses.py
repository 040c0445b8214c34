"""Pose file formats of folder inputs, as a registry.

Each format is a :class:`PoseFormat`: a reader that turns a pose file (or folder) into poses as
the file gives them, and optional rules to recognise it when ``--pose-format`` is ``auto``.
Conventions (inversion, OpenGL axes) and the check that each pose is a rotation are applied by
the caller (:mod:`lookaround_cli.io.folder.scan`), the same for every format.

Adding a format: write its reader (``path, frame_names -> PoseSamples``) and add one line to
:data:`POSE_FORMATS` (see ``docs/extending.md``, "Adding a pose format").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import islice
from pathlib import Path

import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.geometry import se3
from lookaround_cli.io.folder.files import data_lines, floats, natural_key, seconds_to_ns


@dataclass
class PoseSamples:
    """The poses of a pose file, as the file gives them.

    Attributes:
        poses: (N, 4, 4) transforms (or a list of N (4, 4) arrays); for unstamped formats one per
            frame, in frame order.
        stamps_ns: (N,) int64 strictly increasing stamps for stamped formats (the frames' poses
            are interpolated at their stamps), None for formats with one pose per frame.
    """

    poses: np.ndarray | list[np.ndarray]
    stamps_ns: np.ndarray | None = None


PoseReader = Callable[[Path, Sequence[str]], PoseSamples]
"""``read(path, frame_names)``: ``frame_names`` are the colour file stems in frame order (for
formats that match poses to frames by name; most ignore them)."""


@dataclass(frozen=True)
class PoseFormat:
    """One pose file format.

    Attributes:
        name: the ``--pose-format`` value.
        read: the reader (see :data:`PoseReader`).
        stamped: the file has stamps and poses are interpolated at the frame stamps (the frames
            need real stamps); otherwise it has one pose per frame.
        by_name: recognises the format from the path alone (checked first, for every format).
        by_lines: recognises the format from the tokens of the file's first 10 data lines.
        folder: the poses are a folder of files (one per frame), not one file.
    """

    name: str
    read: PoseReader
    stamped: bool = False
    by_name: Callable[[Path], bool] | None = None
    by_lines: Callable[[list[list[str]]], bool] | None = None
    folder: bool = False


def _columns(n: int) -> Callable[[list[list[str]]], bool]:
    """A ``by_lines`` rule: every line has ``n`` numbers."""
    return lambda rows: {len(r) for r in rows} == {n}


def quat_pose(v: Sequence[float], path: Path, lineno: int) -> np.ndarray:
    """(4, 4) transform from ``tx ty tz qx qy qz qw``; a bad quaternion is an error naming the line."""
    try:
        return se3.from_quat_trans(np.asarray(v[3:7]), np.asarray(v[0:3]))
    except ValueError as e:
        raise InputError(f"{path}:{lineno}: {e}") from None


def read_matrix_file(path: Path) -> np.ndarray:
    """(4, 4) transform from a text file of 16 (or 12: the top 3x4) numbers."""
    vals = [x for n, tok in data_lines(path) for x in floats(tok, path, n)]
    if len(vals) not in (12, 16):
        raise InputError(f"{path}: expected a 4x4 (or 3x4) matrix, got {len(vals)} numbers")
    T = np.eye(4)
    T[: len(vals) // 4, :] = np.asarray(vals).reshape(-1, 4)
    return T


def read_open3d_log(path: Path, frame_names: Sequence[str] = ()) -> PoseSamples:
    """Open3D ``trajectory.log``: per pose a metadata line of 3 ints and 4 matrix rows."""
    lines = list(data_lines(path))
    if len(lines) % 5:
        raise InputError(f"{path}: {len(lines)} lines is not a multiple of 5 (metadata line + 4 rows per pose); is it an Open3D log?")
    poses = []
    for k in range(0, len(lines), 5):
        n, meta = lines[k]
        if len(meta) != 3:
            raise InputError(f"{path}:{n}: expected a metadata line of 3 integers, got {' '.join(meta)!r}")
        rows = [floats(tok, path, m, 4) for m, tok in lines[k + 1:k + 5]]
        poses.append(np.asarray(rows, dtype=np.float64))
    return PoseSamples(poses)


def read_tum(path: Path, frame_names: Sequence[str] = ()) -> PoseSamples:
    """TUM ``groundtruth.txt`` (``t tx ty tz qx qy qz qw``): sorted, de-duplicated stamps and poses."""
    stamps, poses = [], []
    for n, tok in data_lines(path):
        v = floats(tok, path, n, 8)
        stamps.append(seconds_to_ns(tok[0], f"{path}:{n}"))
        poses.append(quat_pose(v[1:], path, n))
    if not stamps:
        raise InputError(f"{path}: no poses")
    s = np.asarray(stamps, dtype=np.int64)
    order = np.argsort(s, kind="stable")
    s, first = np.unique(s[order], return_index=True)
    return PoseSamples(np.stack(poses)[order][first], s)


def read_xyzquat(path: Path, frame_names: Sequence[str] = ()) -> PoseSamples:
    """One ``tx ty tz qx qy qz qw`` line per frame (slambook2 ``pose.txt``)."""
    return PoseSamples([quat_pose(floats(tok, path, n, 7), path, n) for n, tok in data_lines(path)])


def read_matrix_folder(path: Path, frame_names: Sequence[str] = ()) -> PoseSamples:
    """A folder of 4x4 text matrices (ScanNet ``pose/``): by colour file stem when every frame has one, else in natural order."""
    files = {p.stem: p for p in path.iterdir() if p.is_file() and p.suffix.lower() == ".txt"}
    if all(s in files for s in frame_names):
        return PoseSamples([read_matrix_file(files[s]) for s in frame_names])
    return PoseSamples([read_matrix_file(p) for p in sorted(files.values(), key=natural_key)])


def read_kitti(path: Path, frame_names: Sequence[str] = ()) -> PoseSamples:
    """KITTI odometry poses: one row-major 3x4 matrix (12 numbers) per line."""
    out = []
    for n, tok in data_lines(path):
        T = np.eye(4)
        T[:3, :] = np.asarray(floats(tok, path, n, 12)).reshape(3, 4)
        out.append(T)
    return PoseSamples(out)


def _open3d_lines(rows: list[list[str]]) -> bool:
    return {len(r) for r in rows[:5]} == {3, 4} and len(rows[0]) == 3


# The registry: the order is the order of the ``--pose-format`` values in messages.
POSE_FORMATS: dict[str, PoseFormat] = {f.name: f for f in (
    PoseFormat("open3d-log", read_open3d_log, by_name=lambda p: not p.is_dir() and p.suffix.lower() == ".log",
               by_lines=_open3d_lines),
    PoseFormat("tum", read_tum, stamped=True, by_name=lambda p: not p.is_dir() and p.name.lower() == "groundtruth.txt",
               by_lines=_columns(8)),
    PoseFormat("xyzquat", read_xyzquat, by_lines=_columns(7)),
    PoseFormat("matrix-folder", read_matrix_folder, by_name=Path.is_dir, folder=True),
    PoseFormat("kitti", read_kitti, by_lines=_columns(12)),
)}


def pose_format_choices() -> tuple[str, ...]:
    """The ``--pose-format`` values: ``auto`` and every registered format."""
    return ("auto", *POSE_FORMATS)


def sniff_pose_format(path: Path) -> str:
    """Recognise the format of a pose file or folder (``--pose-format auto``).

    Name rules are tried first (a folder, a ``.log`` file, ``groundtruth.txt``), then the rules on
    the first 10 data lines.

    Raises:
        InputError: empty file, or no format recognises it.
    """
    for f in POSE_FORMATS.values():
        if f.by_name is not None and f.by_name(path):
            return f.name
    rows = [tok for _, tok in islice(data_lines(path), 10)]
    if not rows:
        raise InputError(f"{path}: pose file is empty")
    for f in POSE_FORMATS.values():
        if f.by_lines is not None and f.by_lines(rows):
            return f.name
    raise InputError(f"{path}: cannot tell the pose format (lines of {sorted({len(r) for r in rows})} numbers); "
                     f"pass folder.pose_format ({', '.join(POSE_FORMATS)})")
