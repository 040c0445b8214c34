"""Folder layouts (TUM RGB-D, posed RGB-D folder) as a registry: how each is recognised and paired.

- ``tum``: ``rgb.txt`` + ``depth.txt`` (``timestamp filename`` lines) and usually
  ``groundtruth.txt``. Colour and depth are paired by nearest stamp; depth scale 5000 per metre.
- ``posed-folder``: a colour image folder (``rgb``, ``color``, ``colour``, ``image``, ``images``)
  and a depth image folder (``depth``, ``depths``) paired by sorted order (or by an association
  file such as Open3D's ``rgbd.match``), with one pose per frame; depth scale 1000 per metre.

An association file (``--association`` or one of ``rgbd.match``, ``associations.txt``, ...)
pairs the images of either layout.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from lookaround_cli.errors import InputError
from lookaround_cli.io.dataset import DEPTH_SCALE_MM
from lookaround_cli.io.folder.files import (
    ASSOCIATION_NAMES,
    DEPTH_DIR_NAMES,
    POSE_FILE_NAMES,
    RGB_DIR_NAMES,
    find_dir,
    find_file,
    relative_name,
    resolve,
)
from lookaround_cli.io.folder.pairing import Pair, pair_sorted_dirs, pair_tum_lists, read_association

if TYPE_CHECKING:
    from lookaround_cli.io.folder.options import FolderOptions

TUM_DEPTH_SCALE = 5000.0


@dataclass(frozen=True)
class FolderLayout:
    """One folder layout.

    Attributes:
        name: the ``layout`` option value.
        detect: recognises a folder of this layout (layouts are tried in registry order).
        pose_files: pose file names searched in the folder when no pose file is given.
        depth_scale: default depth units per metre.
        stamped_pairs: pairs the images by their stamp lists (``root, tolerance_s, source``),
            the default when no association file exists; None: pair by sorted order.
        not_detected: error (``{root}`` filled in) when the layout is forced on a folder it does
            not recognise; None: forcing is allowed (the options name the folders).
    """

    name: str
    detect: Callable[[Path], bool]
    pose_files: tuple[str, ...]
    depth_scale: float
    stamped_pairs: Callable[[Path, float, dict], list[Pair]] | None = None
    not_detected: str | None = None


def _is_tum(root: Path) -> bool:
    return (root / "rgb.txt").is_file() and (root / "depth.txt").is_file()


def _is_posed_folder(root: Path) -> bool:
    return bool(find_dir(root, RGB_DIR_NAMES) and find_dir(root, DEPTH_DIR_NAMES))


# The registry, in detection order (a TUM folder also has rgb/ and depth/ folders).
LAYOUTS: dict[str, FolderLayout] = {f.name: f for f in (
    FolderLayout("tum", _is_tum, ("groundtruth.txt",), TUM_DEPTH_SCALE, stamped_pairs=pair_tum_lists,
                 not_detected="{root}: not a TUM RGB-D folder (rgb.txt and depth.txt missing); check the path or the format"),
    FolderLayout("posed-folder", _is_posed_folder, POSE_FILE_NAMES, DEPTH_SCALE_MM),
)}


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
    return next((layout.name for layout in LAYOUTS.values() if layout.detect(root)), None)


def choose_layout(root: Path, opts: FolderOptions) -> FolderLayout:
    """The layout of an input folder: forced by the options, else detected.

    Raises:
        InputError: a forced layout that does not fit, or a folder of no known layout whose
            colour and depth folders the options do not name.
    """
    name = detect_folder_layout(root) if opts.layout == "auto" else opts.layout
    if name is not None:
        layout = LAYOUTS[name]
        if layout.not_detected is not None and not layout.detect(root):
            raise InputError(layout.not_detected.format(root=root))
        return layout
    if not root.is_dir():
        raise InputError(f"{root}: not a folder")
    if not (opts.rgb_dir and opts.depth_dir):
        raise InputError(f"{root}: neither a TUM folder (rgb.txt + depth.txt) nor a posed RGB-D folder "
                         f"(colour folder {'/'.join(RGB_DIR_NAMES)} + depth folder {'/'.join(DEPTH_DIR_NAMES)}); "
                         f"pass folder.rgb_dir and folder.depth_dir")
    return LAYOUTS["posed-folder"]


def pair_frames(root: Path, layout: FolderLayout, opts: FolderOptions, src: dict) -> list[Pair]:
    """The colour/depth pairs of a folder, in frame order.

    An association file (given, or found in the folder) wins; else the layout's stamp lists
    (unless the options name image folders); else the image folders in sorted order. ``src``
    (the ``dataset.json`` source description) gets what was used.
    """
    assoc = opts.association
    if assoc is None:
        found = find_file(root, ASSOCIATION_NAMES)
        assoc = str(found.relative_to(root)) if found is not None else ("timestamp" if layout.stamped_pairs else None)
    if layout.stamped_pairs is not None and assoc == "timestamp" and opts.rgb_dir is None and opts.depth_dir is None:
        return layout.stamped_pairs(root, opts.association_tolerance_s, src)
    if assoc is not None and assoc != "timestamp":
        apath = resolve(root, assoc)
        if not apath.is_file():
            raise InputError(f"{apath}: association file not found")
        src["association"] = src["association_file"] = relative_name(apath, root)
        return read_association(apath, root)
    return pair_sorted_dirs(root, opts.rgb_dir, opts.depth_dir, src)


def find_pose_source(root: Path, layout: FolderLayout, opts: FolderOptions) -> Path:
    """The pose file (or folder): the one the options name, else the layout's first that exists.

    Raises:
        InputError: a named file that does not exist, or none found.
    """
    if opts.pose_file is not None:
        p = resolve(root, opts.pose_file)
        if not p.exists():
            raise InputError(f"{p}: pose file not found")
        return p
    found = find_file(root, layout.pose_files)
    if found is None:
        raise InputError(f"{root}: no pose file ({', '.join(POSE_FILE_NAMES)}); pass folder.pose_file FILE and folder.pose_format")
    return found
