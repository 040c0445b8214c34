"""Folder inputs for ``lookaround ingest``: TUM RGB-D sequences and posed RGB-D image folders.

Two layouts are recognised (:func:`detect_folder_layout`):

- ``tum``: ``rgb.txt`` + ``depth.txt`` (``timestamp filename`` lines) and usually
  ``groundtruth.txt`` (``t tx ty tz qx qy qz qw``). Colour and depth are paired by nearest stamp
  (default tolerance 20 ms); poses are interpolated at the colour stamp (translation linearly,
  rotation by slerp) and never extrapolated. Depth scale defaults to 5000 units per metre.
- ``posed-folder``: a colour image folder (``rgb``, ``color``, ``colour``, ``image``, ``images``)
  and a depth image folder (``depth``, ``depths``) paired by sorted order (or by an association
  file such as Open3D's ``rgbd.match``), with one pose per frame from ``trajectory.log``
  (Open3D), ``pose.txt`` (``tx ty tz qx qy qz qw``), a KITTI file (12 floats per line) or a
  ``pose/`` folder of 4x4 text matrices (ScanNet export).

Poses are read as camera-to-world, OpenCV camera axes, unless the options say otherwise
(``invert_poses``, ``pose_convention="gl"``). The world frame is left as the file gives it: the
options record whether it is z-up, nothing is guessed.

Every problem is an :class:`~lookaround_cli.errors.InputError` naming the file and what to do.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path

import cv2
import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.geometry import se3
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io.dataset import DEPTH_SCALE_MM, DatasetWriter
from lookaround_cli.io.ingest_stats import IngestStats

RGB_DIR_NAMES = ("rgb", "color", "colour", "image", "images")
DEPTH_DIR_NAMES = ("depth", "depths")
POSE_FILE_NAMES = ("trajectory.log", "*/trajectory.log", "pose.txt", "poses.txt", "groundtruth.txt", "pose")
ASSOCIATION_NAMES = ("rgbd.match", "associations.txt", "association.txt", "associate.txt")
INTRINSICS_NAMES = (
    "intrinsics.json", "intrinsic.json", "camera_intrinsic.json", "camera_intrinsics.json", "camera*.json",
    "intrinsic/intrinsic_color.txt", "intrinsic_color.txt", "intrinsics.txt", "intrinsic.txt", "K.txt",
)
IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".ppm", ".pgm", ".bmp", ".tif", ".tiff")
POSE_FORMATS = ("auto", "open3d-log", "tum", "xyzquat", "matrix-folder", "kitti")
DEPTH_ENCODINGS = ("scaled", "nyu-disparity", "sun-rotated")
TUM_DEPTH_SCALE = 5000.0
# Known TUM RGB-D calibrations, only offered as a hint in error messages (never applied silently).
_TUM_INTRINSICS_HINT = {
    "freiburg1": "--fx 517.3 --fy 516.5 --cx 318.6 --cy 255.3",
    "freiburg2": "--fx 520.9 --fy 521.0 --cx 325.1 --cy 249.7",
    "freiburg3": "--fx 535.4 --fy 539.2 --cx 320.1 --cy 247.6",
}


@dataclass
class FolderOptions:
    """How to read an RGB-D folder; every field has an automatic default.

    Attributes:
        layout: ``auto``, ``tum`` or ``posed-folder`` (force a layout instead of detecting it).
        rgb_dir: colour folder or glob relative to the input folder (default: first of
            ``rgb``, ``color``, ``colour``, ``image``, ``images`` that exists).
        depth_dir: depth folder or glob (default: ``depth`` or ``depths``).
        pose_file: pose file or folder relative to the input (default: ``trajectory.log``,
            ``*/trajectory.log``, ``pose.txt``, ``poses.txt``, ``groundtruth.txt``, ``pose/``).
        pose_format: one of ``auto``, ``open3d-log``, ``tum``, ``xyzquat``, ``matrix-folder``, ``kitti``.
        pose_convention: ``cv`` (OpenCV camera axes) or ``gl`` (OpenGL/Habitat axes: y up,
            looking down -z; converted to OpenCV).
        invert_poses: the file holds world-to-camera transforms; invert them.
        depth_scale: depth units per metre (default 1000, TUM layout 5000). Float depth images
            are taken as metres unless this is given.
        depth_encoding: ``scaled``, ``nyu-disparity`` (raw Kinect disparity PGM) or
            ``sun-rotated`` (SUN RGB-D bit-rotated PNG).
        intrinsics_file: Open3D ``PinholeCameraIntrinsic`` JSON, simple JSON with
            ``fx, fy, cx, cy[, width, height]``, or a text 3x3 / 4x4 (ScanNet) matrix.
        fx, fy, cx, cy: explicit intrinsics (px); override ``intrinsics_file``.
        association: a pairing file (``rgbd.match``-style ``depth colour`` lines, or TUM
            ``associate.py`` output ``t rgb t depth``), or ``"timestamp"`` to pair TUM lists by
            nearest stamp. Default: an ``rgbd.match``/``associations.txt`` in the folder, else
            timestamps for the TUM layout, else sorted order.
        association_tolerance_s: largest colour-depth stamp difference when pairing by stamps (s).
        max_pose_gap_s: largest gap between the two pose samples a TUM pose is interpolated from (s).
        frame_rate: frames per second used to synthesise stamps when the folder has none.
        world_z_up: the world frame of the poses is z-up (recorded in the dataset; poses are
            never rotated to make it so).
    """

    layout: str = "auto"
    rgb_dir: str | None = None
    depth_dir: str | None = None
    pose_file: str | None = None
    pose_format: str = "auto"
    pose_convention: str = "cv"
    invert_poses: bool = False
    depth_scale: float | None = None
    depth_encoding: str = "scaled"
    intrinsics_file: str | None = None
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    association: str | None = None
    association_tolerance_s: float = 0.02
    max_pose_gap_s: float = 0.5
    frame_rate: float = 30.0
    world_z_up: bool = False

    def validate(self) -> "FolderOptions":
        """Check enumerated values.

        Raises:
            InputError: naming the option and its allowed values.
        """
        if self.layout not in ("auto", "tum", "posed-folder"):
            raise InputError(f"folder layout {self.layout!r} unknown; use auto, tum or posed-folder")
        if self.pose_format not in POSE_FORMATS:
            raise InputError(f"pose format {self.pose_format!r} unknown; use one of {', '.join(POSE_FORMATS)}")
        if self.pose_convention not in ("cv", "gl"):
            raise InputError(f"pose convention {self.pose_convention!r} unknown; use cv or gl")
        if self.depth_encoding not in DEPTH_ENCODINGS:
            raise InputError(f"depth encoding {self.depth_encoding!r} unknown; use one of {', '.join(DEPTH_ENCODINGS)}")
        if self.depth_scale is not None and not self.depth_scale > 0:
            raise InputError(f"depth scale must be positive (units per metre), got {self.depth_scale}")
        if not self.frame_rate > 0:
            raise InputError(f"frame rate must be positive, got {self.frame_rate}")
        given = [v is not None for v in (self.fx, self.fy, self.cx, self.cy)]
        if any(given) and not all(given):
            raise InputError("give all four of --fx --fy --cx --cy, or none (then an intrinsics file is used)")
        return self


@dataclass
class FolderFrame:
    """One frame of a folder input, before it is read.

    Attributes:
        stamp_ns: stamp in integer nanoseconds (synthesised from the frame rate when the folder has none).
        rgb_path: colour image file.
        depth_path: depth image file, or None when no depth matched this colour frame.
        T_world_cam: (4, 4) camera-to-world transform (OpenCV camera axes), or None when no pose exists.
        source_index: position of the frame in the folder's colour list (after pairing).
        drop_reason: why the frame cannot be written (missing pose or depth), None when it can.
    """

    stamp_ns: int
    rgb_path: Path
    depth_path: Path | None
    T_world_cam: np.ndarray | None
    source_index: int
    drop_reason: str | None = None


# ----------------------------------------------------------------------------------------------
# small parsing helpers


def _natural_key(p: Path) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)]


def _seconds_to_ns(text: str, where: str) -> int:
    try:
        return int((Decimal(text) * 1_000_000_000).to_integral_value())
    except InvalidOperation:
        raise InputError(f"{where}: {text!r} is not a timestamp in seconds") from None


def _data_lines(path: Path) -> Iterator[tuple[int, list[str]]]:
    """(1-based line number, tokens) of the non-empty, non-comment lines of a text file."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read ({e})") from None
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].replace(",", " ").strip()
        if line:
            yield n, line.split()


def _floats(tokens: list[str], path: Path, lineno: int, count: int | None = None) -> list[float]:
    try:
        vals = [float(t) for t in tokens]
    except ValueError:
        raise InputError(f"{path}:{lineno}: expected numbers, got {' '.join(tokens)!r}") from None
    if count is not None and len(vals) != count:
        raise InputError(f"{path}:{lineno}: expected {count} numbers, got {len(vals)}; check --pose-format")
    return vals


def _is_glob(s: str) -> bool:
    return any(c in s for c in "*?[")


def _list_images(root: Path, spec: str, what: str) -> tuple[Path | str, list[Path]]:
    """Image files of a folder name or glob, naturally sorted."""
    if _is_glob(spec):
        files = [p for p in (Path(spec).parent.glob(Path(spec).name) if Path(spec).is_absolute() else root.glob(spec))
                 if p.suffix.lower() in IMAGE_EXTS]
        origin: Path | str = spec
    else:
        d = root / spec
        if not d.is_dir():
            raise InputError(f"{d}: {what} folder not found; pass --{what}-dir")
        files = [p for p in d.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTS]
        origin = d
    if not files:
        raise InputError(f"{root / spec}: no {what} images ({', '.join(IMAGE_EXTS)}) found; pass --{what}-dir")
    return origin, sorted(files, key=_natural_key)


def _find_dir(root: Path, names: tuple[str, ...]) -> str | None:
    for n in names:
        if (root / n).is_dir():
            return n
    return None


def _find_file(root: Path, names: tuple[str, ...]) -> Path | None:
    for n in names:
        hits = sorted(root.glob(n)) if _is_glob(n) else ([root / n] if (root / n).exists() else [])
        if hits:
            return hits[0]
    return None


def _resolve(root: Path, name: str) -> Path:
    """A user-given path: absolute, relative to the working directory if it exists there, else to ``root``."""
    p = Path(name)
    return p if p.is_absolute() or (p.exists() and not (root / p).exists()) else root / p


def detect_folder_layout(path: Path | str) -> str | None:
    """Recognise a folder input.

    Args:
        path: candidate input folder.

    Returns:
        ``"tum"`` (``rgb.txt`` and ``depth.txt``), ``"posed-folder"`` (a colour and a depth image
        folder), or None.
    """
    root = Path(path)
    if not root.is_dir():
        return None
    if (root / "rgb.txt").is_file() and (root / "depth.txt").is_file():
        return "tum"
    if _find_dir(root, RGB_DIR_NAMES) and _find_dir(root, DEPTH_DIR_NAMES):
        return "posed-folder"
    return None


# ----------------------------------------------------------------------------------------------
# pairing colour and depth


@dataclass
class _Pair:
    rgb: Path
    depth: Path | None
    stamp_ns: int | None
    drop_reason: str | None = None


def _read_stamped_list(path: Path) -> tuple[np.ndarray, list[Path]]:
    """TUM ``rgb.txt``/``depth.txt``: (N,) int64 stamps and files (relative to the list's folder)."""
    stamps, files = [], []
    for n, tok in _data_lines(path):
        if len(tok) < 2:
            raise InputError(f"{path}:{n}: expected 'timestamp filename'")
        stamps.append(_seconds_to_ns(tok[0], f"{path}:{n}"))
        files.append(path.parent / tok[1])
    if not files:
        raise InputError(f"{path}: lists no images")
    return np.asarray(stamps, dtype=np.int64), files


def associate_by_stamp(a_ns: np.ndarray, b_ns: np.ndarray, tol_ns: int) -> np.ndarray:
    """Pair each stamp of ``a`` with the nearest unused stamp of ``b`` within a tolerance.

    Greedy by increasing difference, like TUM's ``associate.py``, so every ``b`` is used once.

    Args:
        a_ns: (N,) int64 stamps.
        b_ns: (M,) int64 stamps.
        tol_ns: largest allowed difference (ns).

    Returns:
        (N,) int64 index into ``b`` for each ``a``, -1 where none matched.
    """
    a_ns, b_ns = np.asarray(a_ns, np.int64), np.asarray(b_ns, np.int64)
    out = np.full(len(a_ns), -1, dtype=np.int64)
    if not len(a_ns) or not len(b_ns):
        return out
    order = np.argsort(b_ns, kind="stable")
    bs = b_ns[order]
    pos = np.searchsorted(bs, a_ns)
    # Candidates: the two neighbours of each a in sorted b.
    cand_a = np.concatenate([np.arange(len(a_ns))] * 2)
    cand_b = np.concatenate([np.clip(pos - 1, 0, len(bs) - 1), np.clip(pos, 0, len(bs) - 1)])
    diff = np.abs(a_ns[cand_a] - bs[cand_b])
    keep = diff <= tol_ns
    cand_a, cand_b, diff = cand_a[keep], cand_b[keep], diff[keep]
    used_b = np.zeros(len(bs), dtype=bool)
    for k in np.argsort(diff, kind="stable"):
        ia, ib = cand_a[k], cand_b[k]
        if out[ia] < 0 and not used_b[ib]:
            out[ia] = order[ib]
            used_b[ib] = True
    return out


def _looks_depth(token: str) -> bool:
    parts = [p.lower() for p in Path(token).parts]
    return any(p in DEPTH_DIR_NAMES for p in parts[:-1]) or "depth" in parts[-1]


def _read_association(path: Path, root: Path) -> list[_Pair]:
    """Pairs from an association file: ``depth colour`` (Open3D ``rgbd.match``) or ``t rgb t depth``."""
    pairs = []
    for n, tok in _data_lines(path):
        if len(tok) == 2:
            depth, rgb = tok
            if _looks_depth(rgb) and not _looks_depth(depth):
                depth, rgb = rgb, depth
            stamp = None
        elif len(tok) == 4:
            t_rgb, rgb, t_depth, depth = tok
            if _looks_depth(rgb) and not _looks_depth(depth):
                t_rgb, rgb, t_depth, depth = t_depth, depth, t_rgb, rgb
            stamp = _seconds_to_ns(t_rgb, f"{path}:{n}")
        else:
            raise InputError(f"{path}:{n}: expected 'depth colour' or 't colour t depth', got {len(tok)} fields")
        files = []
        for name in (rgb, depth):
            p = _resolve(path.parent, name)
            if not p.exists() and (root / name).exists():
                p = root / name
            if not p.is_file():
                raise InputError(f"{path}:{n}: {p} does not exist; fix the association file")
            files.append(p)
        pairs.append(_Pair(files[0], files[1], stamp))
    if not pairs:
        raise InputError(f"{path}: association file lists no pairs")
    return pairs


def _stamps_from_names(files: list[Path]) -> list[int] | None:
    """Stamps from names like ``1305031102.175304.png`` (TUM style), or None if not all have one."""
    pat = re.compile(r"^\d+\.\d+$")
    if files and all(pat.match(f.stem) for f in files):
        return [_seconds_to_ns(f.stem, str(f)) for f in files]
    return None


# ----------------------------------------------------------------------------------------------
# poses


def _read_open3d_log(path: Path) -> list[np.ndarray]:
    """Open3D ``trajectory.log``: per pose a metadata line of 3 ints and 4 matrix rows."""
    lines = list(_data_lines(path))
    if len(lines) % 5:
        raise InputError(f"{path}: {len(lines)} lines is not a multiple of 5 (metadata line + 4 rows per pose); is it an Open3D log?")
    poses = []
    for k in range(0, len(lines), 5):
        n, meta = lines[k]
        if len(meta) != 3:
            raise InputError(f"{path}:{n}: expected a metadata line of 3 integers, got {' '.join(meta)!r}")
        rows = [_floats(tok, path, m, 4) for m, tok in lines[k + 1:k + 5]]
        poses.append(np.asarray(rows, dtype=np.float64))
    return poses


def _read_xyzquat(path: Path) -> list[np.ndarray]:
    return [_quat_pose(_floats(tok, path, n, 7), path, n) for n, tok in _data_lines(path)]


def _quat_pose(v: list[float], path: Path, lineno: int) -> np.ndarray:
    try:
        return se3.from_quat_trans(np.asarray(v[3:7]), np.asarray(v[0:3]))
    except ValueError as e:
        raise InputError(f"{path}:{lineno}: {e}") from None


def _read_kitti(path: Path) -> list[np.ndarray]:
    out = []
    for n, tok in _data_lines(path):
        T = np.eye(4)
        T[:3, :] = np.asarray(_floats(tok, path, n, 12)).reshape(3, 4)
        out.append(T)
    return out


def _read_tum_poses(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """TUM ``groundtruth.txt``: (N,) int64 strictly increasing stamps and (N, 4, 4) poses."""
    stamps, poses = [], []
    for n, tok in _data_lines(path):
        v = _floats(tok, path, n, 8)
        stamps.append(_seconds_to_ns(tok[0], f"{path}:{n}"))
        poses.append(_quat_pose(v[1:], path, n))
    if not stamps:
        raise InputError(f"{path}: no poses")
    s = np.asarray(stamps, dtype=np.int64)
    order = np.argsort(s, kind="stable")
    s, first = np.unique(s[order], return_index=True)
    return s, np.stack(poses)[order][first]


def _read_matrix_file(path: Path) -> np.ndarray:
    vals = [x for n, tok in _data_lines(path) for x in _floats(tok, path, n)]
    if len(vals) not in (12, 16):
        raise InputError(f"{path}: expected a 4x4 (or 3x4) matrix, got {len(vals)} numbers")
    T = np.eye(4)
    T[: len(vals) // 4, :] = np.asarray(vals).reshape(-1, 4)
    return T


def _sniff_pose_format(path: Path) -> str:
    if path.is_dir():
        return "matrix-folder"
    if path.suffix.lower() == ".log":
        return "open3d-log"
    if path.name.lower() == "groundtruth.txt":
        return "tum"
    lines = list(_data_lines(path))[:10]
    if not lines:
        raise InputError(f"{path}: pose file is empty")
    widths = {len(tok) for _, tok in lines}
    by_width = {8: "tum", 7: "xyzquat", 12: "kitti"}
    if len(widths) == 1 and widths <= set(by_width):
        return by_width[widths.pop()]
    if {len(tok) for _, tok in lines[:5]} == {3, 4} and len(lines[0][1]) == 3:
        return "open3d-log"
    raise InputError(f"{path}: cannot tell the pose format (lines of {sorted(widths)} numbers); pass --pose-format "
                     f"({', '.join(POSE_FORMATS[1:])})")


def _convert_pose(T: np.ndarray, opts: FolderOptions) -> np.ndarray:
    if opts.invert_poses:
        T = se3.invert(T)
    if opts.pose_convention == "gl":
        T = T @ se3.T_GL_CV  # T_world_gl @ T_gl_cv
    return T


def _pose_ok(T: np.ndarray) -> bool:
    if not np.all(np.isfinite(T)):
        return False
    R = T[:3, :3]
    return bool(np.abs(R.T @ R - np.eye(3)).max() < 1e-3 and np.linalg.det(R) > 0)


# ----------------------------------------------------------------------------------------------
# scanning a folder


@dataclass
class FolderScan:
    """The frames a folder holds and how they were found.

    Attributes:
        root: the input folder.
        layout: ``tum`` or ``posed-folder``.
        frames: every colour frame, in order, with its depth and pose (or the reason it has none).
        source: description for ``dataset.json`` (files, formats, conventions).
        depth_scale: depth units per metre used.
        synthetic_stamps: stamps were made up from the frame rate.
    """

    root: Path
    layout: str
    frames: list[FolderFrame]
    source: dict
    depth_scale: float
    synthetic_stamps: bool


def _pairs_for(root: Path, layout: str, opts: FolderOptions, src: dict) -> list[_Pair]:
    assoc = opts.association
    if assoc is None:
        found = _find_file(root, ASSOCIATION_NAMES)
        assoc = str(found.relative_to(root)) if found is not None else ("timestamp" if layout == "tum" else None)
    if layout == "tum" and assoc == "timestamp" and opts.rgb_dir is None and opts.depth_dir is None:
        rgb_ns, rgb_files = _read_stamped_list(root / "rgb.txt")
        depth_ns, depth_files = _read_stamped_list(root / "depth.txt")
        tol = int(round(opts.association_tolerance_s * 1e9))
        match = associate_by_stamp(rgb_ns, depth_ns, tol)
        src.update(rgb="rgb.txt", depth="depth.txt", association=f"nearest stamp within {opts.association_tolerance_s * 1e3:g} ms")
        reason = f"no depth within {opts.association_tolerance_s * 1e3:g} ms"
        return [_Pair(f, depth_files[m] if m >= 0 else None, int(t), None if m >= 0 else reason)
                for f, t, m in zip(rgb_files, rgb_ns, match)]
    if assoc is not None and assoc != "timestamp":
        apath = _resolve(root, assoc)
        if not apath.is_file():
            raise InputError(f"{apath}: association file not found")
        src["association"] = src["association_file"] = str(apath.relative_to(root) if apath.is_relative_to(root) else apath)
        return _read_association(apath, root)
    rgb_spec = opts.rgb_dir or _find_dir(root, RGB_DIR_NAMES)
    depth_spec = opts.depth_dir or _find_dir(root, DEPTH_DIR_NAMES)
    if rgb_spec is None or depth_spec is None:
        raise InputError(f"{root}: no {'colour' if rgb_spec is None else 'depth'} folder "
                         f"({'/'.join(RGB_DIR_NAMES if rgb_spec is None else DEPTH_DIR_NAMES)}); pass --rgb-dir/--depth-dir")
    rgb_origin, rgb_files = _list_images(root, rgb_spec, "rgb")
    depth_origin, depth_files = _list_images(root, depth_spec, "depth")
    src.update(rgb=str(rgb_spec), depth=str(depth_spec), association="sorted order")
    if len(rgb_files) != len(depth_files):
        raise InputError(f"{root}: {len(rgb_files)} colour images in {rgb_origin} but {len(depth_files)} depth images in "
                         f"{depth_origin}; add an rgbd.match file ('depth colour' per line) or pass --association FILE to say how they pair")
    named = _stamps_from_names(rgb_files)
    stamps: list[int | None] = list(named) if named else [None] * len(rgb_files)
    return [_Pair(r, d, s) for r, d, s in zip(rgb_files, depth_files, stamps)]


def _find_pose_source(root: Path, layout: str, opts: FolderOptions) -> Path:
    if opts.pose_file is not None:
        p = _resolve(root, opts.pose_file)
        if not p.exists():
            raise InputError(f"{p}: pose file not found")
        return p
    found = _find_file(root, ("groundtruth.txt",) if layout == "tum" else POSE_FILE_NAMES)
    if found is None:
        raise InputError(f"{root}: no pose file ({', '.join(POSE_FILE_NAMES)}); pass --pose-file FILE and --pose-format")
    return found


def _attach_poses(pairs: list[_Pair], stamps: np.ndarray, synthetic: bool, pose_path: Path, fmt: str,
                  opts: FolderOptions, root: Path, pairs_desc: str) -> list[tuple[np.ndarray | None, str | None]]:
    """(pose or None, drop reason) for each pair; ``pairs_desc`` names where the pairs came from."""
    if fmt == "tum":
        if synthetic:
            raise InputError(f"{pose_path}: poses are stamped but the colour frames have no stamps; use a TUM folder "
                             f"(rgb.txt) or an association file with stamps")
        gt_ns, gt = _read_tum_poses(pose_path)
        return _interpolate_poses(stamps, gt_ns, gt, opts)
    if fmt == "matrix-folder":
        files = {p.stem: p for p in pose_path.iterdir() if p.is_file() and p.suffix.lower() == ".txt"}
        stems = [pr.rgb.stem for pr in pairs]
        if all(s in files for s in stems):
            raw = [_read_matrix_file(files[s]) for s in stems]
        else:
            ordered = sorted(files.values(), key=_natural_key)
            _check_counts(root, pairs, len(ordered), pose_path, pairs_desc)
            raw = [_read_matrix_file(p) for p in ordered]
    else:
        reader = {"open3d-log": _read_open3d_log, "xyzquat": _read_xyzquat, "kitti": _read_kitti}[fmt]
        raw = reader(pose_path)
        _check_counts(root, pairs, len(raw), pose_path, pairs_desc)
    out: list[tuple[np.ndarray | None, str | None]] = []
    for T in raw:
        if _pose_ok(T):
            out.append((_convert_pose(T, opts), None))
        else:
            out.append((None, "invalid pose (non-finite or not a rotation)"))
    return out


def _check_counts(root: Path, pairs: list[_Pair], n_poses: int, pose_path: Path, pairs_desc: str) -> None:
    if n_poses == len(pairs):
        return
    raise InputError(f"{root}: {len(pairs)} {pairs_desc} but {n_poses} poses in {pose_path}; the counts must agree "
                     f"(one pose per frame pair; an rgbd.match / --association FILE says which colour and depth images make the frames)")


def _interpolate_poses(stamps: np.ndarray, gt_ns: np.ndarray, gt: np.ndarray,
                       opts: FolderOptions) -> list[tuple[np.ndarray | None, str | None]]:
    out: list[tuple[np.ndarray | None, str | None]] = [(None, "no pose (outside the groundtruth time span)")] * len(stamps)
    inside = (stamps >= gt_ns[0]) & (stamps <= gt_ns[-1])
    k = np.clip(np.searchsorted(gt_ns, stamps), 1, max(len(gt_ns) - 1, 1))
    gap = gt_ns[k] - gt_ns[k - 1] if len(gt_ns) > 1 else np.zeros(len(stamps), np.int64)
    exact = np.isin(stamps, gt_ns)
    ok = inside & ((gap <= opts.max_pose_gap_s * 1e9) | exact)
    if ok.any():
        poses = se3.interpolate(gt_ns, gt, stamps[ok])
        for i, T in zip(np.flatnonzero(ok), poses):
            out[i] = (_convert_pose(T, opts), None)
    for i in np.flatnonzero(inside & ~ok):
        out[i] = (None, f"no pose (groundtruth gap over {opts.max_pose_gap_s:g} s)")
    return out


def scan_folder(path: Path | str, opts: FolderOptions | None = None) -> FolderScan:
    """List the frames of a folder input with their depth files and poses (no image is read).

    Args:
        path: the input folder.
        opts: reading options (defaults: everything detected).

    Returns:
        The scan; frames without depth or pose carry a ``drop_reason``.

    Raises:
        InputError: if the folder is not a known layout, a file is missing or malformed, or
            colour, depth and pose counts disagree without an association file.
    """
    root = Path(path)
    opts = (opts or FolderOptions()).validate()
    layout = detect_folder_layout(root) if opts.layout == "auto" else opts.layout
    if layout == "tum" and not ((root / "rgb.txt").is_file() and (root / "depth.txt").is_file()):
        raise InputError(f"{root}: not a TUM RGB-D folder (rgb.txt and depth.txt missing); check the path or the format")
    if layout is None:
        if not root.is_dir():
            raise InputError(f"{root}: not a folder")
        if not (opts.rgb_dir and opts.depth_dir):
            raise InputError(f"{root}: neither a TUM folder (rgb.txt + depth.txt) nor a posed RGB-D folder "
                             f"(colour folder {'/'.join(RGB_DIR_NAMES)} + depth folder {'/'.join(DEPTH_DIR_NAMES)}); "
                             f"pass --rgb-dir and --depth-dir")
        layout = "posed-folder"
    src: dict = {"type": "folder", "layout": layout, "path": str(root)}
    pairs = _pairs_for(root, layout, opts, src)
    if src.get("association_file"):
        pairs_desc = f"frames in the association file {src['association_file']}"
    else:
        pairs_desc = f"colour/depth image pairs in {src.get('rgb')} and {src.get('depth')}"
    synthetic = any(p.stamp_ns is None for p in pairs)
    if synthetic:
        stamps = np.rint(np.arange(len(pairs)) * (1e9 / opts.frame_rate)).astype(np.int64)
    else:
        stamps = np.asarray([p.stamp_ns for p in pairs], dtype=np.int64)
    pose_path = _find_pose_source(root, layout, opts)
    fmt = opts.pose_format if opts.pose_format != "auto" else _sniff_pose_format(pose_path)
    poses = _attach_poses(pairs, stamps, synthetic, pose_path, fmt, opts, root, pairs_desc)
    depth_scale = opts.depth_scale or (TUM_DEPTH_SCALE if layout == "tum" else DEPTH_SCALE_MM)
    frames = [
        FolderFrame(int(t), p.rgb, p.depth, T, i, p.drop_reason or reason)
        for i, (p, t, (T, reason)) in enumerate(zip(pairs, stamps, poses))
    ]
    src.update(
        poses=str(pose_path.relative_to(root) if pose_path.is_relative_to(root) else pose_path),
        pose_format=fmt, pose_convention=opts.pose_convention, poses_inverted=opts.invert_poses,
        pose_meaning="T_world_cam (camera-to-world)", world_up="z" if opts.world_z_up else "as given (not z-up)",
        depth_encoding=opts.depth_encoding, depth_scale=depth_scale,
        stamps="synthesised at %g Hz" % opts.frame_rate if synthetic else "from the input",
    )
    return FolderScan(root, layout, frames, src, depth_scale, synthetic)


def iter_folder_frames(path: Path | str, opts: FolderOptions | None = None) -> Iterator[FolderFrame]:
    """Iterate the frames of a folder input (see :func:`scan_folder`), including those without a pose."""
    yield from scan_folder(path, opts).frames


# ----------------------------------------------------------------------------------------------
# intrinsics


def _size(path: Path, w: int | None, h: int | None) -> tuple[int, int]:
    if w is None or h is None:
        raise InputError(f"{path}: the intrinsics file gives no image size; pass --width and --height")
    return int(w), int(h)


def _intrinsics_from_json(path: Path, width: int | None, height: int | None) -> Intrinsics:
    try:
        d = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"{path}: cannot read intrinsics JSON ({e})") from None
    if not isinstance(d, dict):
        raise InputError(f"{path}: intrinsics JSON must be an object")
    if isinstance(d.get("intrinsics"), dict):
        d = {**d, **d["intrinsics"]}
    w, h = _size(path, d.get("width", width), d.get("height", height))
    try:
        if "intrinsic_matrix" in d:  # Open3D PinholeCameraIntrinsic: column-major
            intr = Intrinsics.from_K(np.asarray(d["intrinsic_matrix"], dtype=np.float64).reshape(3, 3).T, w, h)
        elif "K" in d or "camera_matrix" in d:
            intr = Intrinsics.from_K(np.asarray(d.get("K", d.get("camera_matrix")), dtype=np.float64).reshape(3, 3), w, h)
        elif all(k in d for k in ("fx", "fy", "cx", "cy")):
            intr = Intrinsics(float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]), w, h)
        else:
            raise InputError(f"{path}: no intrinsic_matrix, K or fx/fy/cx/cy in the JSON; pass --fx --fy --cx --cy")
    except (TypeError, ValueError) as e:
        raise InputError(f"{path}: bad intrinsics values ({e})") from None
    if width is not None and height is not None and (w, h) != (width, height):
        raise InputError(f"{path}: intrinsics are for {w}x{h} images but the colour images are {width}x{height}; "
                         f"give intrinsics for the image size")
    return intr


def _intrinsics_from_text(path: Path, width: int | None, height: int | None) -> Intrinsics:
    vals = [x for n, tok in _data_lines(path) for x in _floats(tok, path, n)]
    if len(vals) == 9:
        K = np.asarray(vals).reshape(3, 3)
    elif len(vals) == 16:  # ScanNet intrinsic_color.txt
        K = np.asarray(vals).reshape(4, 4)[:3, :3]
    elif len(vals) == 4:
        K = np.array([[vals[0], 0, vals[2]], [0, vals[1], vals[3]], [0, 0, 1]])
    else:
        raise InputError(f"{path}: expected a 3x3 or 4x4 matrix (or fx fy cx cy), got {len(vals)} numbers")
    width, height = _size(path, width, height)
    intr = Intrinsics.from_K(K, width, height)
    if not (0 < intr.cx < width and 0 < intr.cy < height):
        raise InputError(f"{path}: principal point ({intr.cx:g}, {intr.cy:g}) lies outside the {width}x{height} images; "
                         f"are these intrinsics for another resolution (ScanNet: intrinsic_depth vs intrinsic_color)?")
    return intr


def read_intrinsics_file(path: Path | str, width: int | None = None, height: int | None = None) -> Intrinsics:
    """Read an intrinsics file.

    Formats: Open3D ``PinholeCameraIntrinsic`` JSON (column-major ``intrinsic_matrix``), JSON with
    ``K``/``camera_matrix`` (row-major 3x3) or ``fx, fy, cx, cy`` (``width``, ``height``
    optional), a text 3x3 matrix, a text 4x4 matrix (ScanNet ``intrinsic_color.txt``), or text
    ``fx fy cx cy``.

    Args:
        path: the file.
        width, height: image size (px); needed when the file has none, checked when it has one.

    Returns:
        Validated intrinsics.

    Raises:
        InputError: unreadable file, unknown content, no size, or a size that differs from the one given.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: intrinsics file not found")
    intr = _intrinsics_from_json(path, width, height) if path.suffix.lower() == ".json" else _intrinsics_from_text(path, width, height)
    try:
        return intr.validate(str(path))
    except ValueError as e:
        raise InputError(str(e)) from None


def read_folder_intrinsics(path: Path | str, opts: FolderOptions, width: int, height: int) -> Intrinsics:
    """Intrinsics of a folder input's (registered) colour and depth images.

    Explicit ``fx, fy, cx, cy`` win; else ``intrinsics_file``; else a known file in the folder
    (``intrinsics.json``, ``camera*.json``, ``intrinsic/intrinsic_color.txt``, ...).

    Args:
        path: the input folder.
        opts: options.
        width, height: colour image size (px).

    Returns:
        Validated intrinsics.

    Raises:
        InputError: if none can be found or they do not fit the images.
    """
    root = Path(path)
    opts.validate()
    if opts.fx is not None:
        assert opts.fy is not None and opts.cx is not None and opts.cy is not None  # validate(): all four or none
        intr = Intrinsics(float(opts.fx), float(opts.fy), float(opts.cx), float(opts.cy), int(width), int(height))
        where = "--fx/--fy/--cx/--cy"
    else:
        f = _resolve(root, opts.intrinsics_file) if opts.intrinsics_file else _find_file(root, INTRINSICS_NAMES)
        if f is None:
            hint = next((f" (TUM {k}: {v})" for k, v in _TUM_INTRINSICS_HINT.items() if k in root.resolve().name), "")
            raise InputError(f"{root}: no intrinsics file found; pass --intrinsics FILE or --fx --fy --cx --cy{hint}")
        return read_intrinsics_file(f, width, height)
    try:
        return intr.validate(where)
    except ValueError as e:
        raise InputError(str(e)) from None


# ----------------------------------------------------------------------------------------------
# reading images


def decode_depth(raw: np.ndarray, encoding: str = "scaled", scale: float = DEPTH_SCALE_MM,
                 float_is_metres: bool = True) -> np.ndarray:
    """Decode a raw depth image into metres.

    Args:
        raw: (H, W) image as read by OpenCV (uint16, or float for metric depth).
        encoding: ``scaled`` (value / scale), ``nyu-disparity`` (raw Kinect disparity, byte
            swapped, metres = 351.3 / (1092.5 - d), invalid when d >= 1092) or ``sun-rotated``
            (mm = ((v >> 3) | (v << 13)) & 0xFFFF, then / scale).
        scale: units per metre for ``scaled`` and ``sun-rotated``.
        float_is_metres: take float images as metres, ignoring ``scale``.

    Returns:
        (H, W) float32 metres, 0 = invalid.
    """
    if encoding == "nyu-disparity":
        d = raw.astype(np.uint16).byteswap().astype(np.float32)
        with np.errstate(divide="ignore"):
            m = np.float32(351.3) / (np.float32(1092.5) - d)
        return np.where(d < 1092, m, 0).astype(np.float32)
    if encoding == "sun-rotated":
        v = raw.astype(np.uint32)
        mm = ((v >> 3) | (v << 13)) & 0xFFFF
        return (mm.astype(np.float32) / np.float32(scale)).astype(np.float32)
    if np.issubdtype(raw.dtype, np.floating):
        d = raw.astype(np.float32) if float_is_metres else raw.astype(np.float32) / np.float32(scale)
        return np.where(np.isfinite(d) & (d > 0), d, 0).astype(np.float32)
    return raw.astype(np.float32) / np.float32(scale)


def read_depth_file(path: Path, opts: FolderOptions, scale: float) -> np.ndarray:
    """Read and decode one depth image to (H, W) float32 metres (0 = invalid).

    Raises:
        InputError: if unreadable or not single-channel.
    """
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise InputError(f"{path}: cannot read depth image")
    if raw.ndim != 2:
        raise InputError(f"{path}: depth must be a single-channel image, got shape {raw.shape}; pass the right --depth-dir")
    if raw.dtype == np.uint8:
        raise InputError(f"{path}: depth is 8-bit (a visualisation?); metric 16-bit or float depth is needed")
    return decode_depth(raw, opts.depth_encoding, scale, float_is_metres=opts.depth_scale is None)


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
