"""Intrinsics of folder inputs: explicit values, a file given by the user, or a known file in the folder.

Files: Open3D ``PinholeCameraIntrinsic`` JSON, JSON with ``K``/``camera_matrix`` or
``fx, fy, cx, cy``, a text 3x3 / 4x4 (ScanNet) matrix, or text ``fx fy cx cy``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io.folder.files import data_lines, find_file, floats, resolve
from lookaround_cli.io.folder.options import FolderOptions

INTRINSICS_NAMES = (
    "intrinsics.json", "intrinsic.json", "camera_intrinsic.json", "camera_intrinsics.json", "camera*.json",
    "intrinsic/intrinsic_color.txt", "intrinsic_color.txt", "intrinsics.txt", "intrinsic.txt", "K.txt",
)
# Known TUM RGB-D calibrations, only offered as a hint in error messages (never applied silently).
_TUM_INTRINSICS_HINT = {
    "freiburg1": "folder.fx 517.3 folder.fy 516.5 folder.cx 318.6 folder.cy 255.3",
    "freiburg2": "folder.fx 520.9 folder.fy 521.0 folder.cx 325.1 folder.cy 249.7",
    "freiburg3": "folder.fx 535.4 folder.fy 539.2 folder.cx 320.1 folder.cy 247.6",
}


def _size(path: Path, w: int | None, h: int | None) -> tuple[int, int]:
    if w is None or h is None:
        raise InputError(f"{path}: the intrinsics file gives no image size; pass `width` and `height`")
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
            raise InputError(f"{path}: no intrinsic_matrix, K or fx/fy/cx/cy in the JSON; pass folder.fx folder.fy folder.cx folder.cy")
    except (TypeError, ValueError) as e:
        raise InputError(f"{path}: bad intrinsics values ({e})") from None
    if width is not None and height is not None and (w, h) != (width, height):
        raise InputError(f"{path}: intrinsics are for {w}x{h} images but the colour images are {width}x{height}; "
                         f"give intrinsics for the image size")
    return intr


def _intrinsics_from_text(path: Path, width: int | None, height: int | None) -> Intrinsics:
    vals = [x for n, tok in data_lines(path) for x in floats(tok, path, n)]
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
        where = "folder.fx/folder.fy/folder.cx/folder.cy"
    else:
        f = resolve(root, opts.intrinsics_file) if opts.intrinsics_file else find_file(root, INTRINSICS_NAMES)
        if f is None:
            hint = next((f" (TUM {k}: {v})" for k, v in _TUM_INTRINSICS_HINT.items() if k in root.resolve().name), "")
            raise InputError(f"{root}: no intrinsics file found; pass folder.intrinsics_file FILE or folder.fx folder.fy folder.cx folder.cy{hint}")
        return read_intrinsics_file(f, width, height)
    try:
        return intr.validate(where)
    except ValueError as e:
        raise InputError(str(e)) from None
