"""Folder inputs for ``lookaround ingest``: TUM RGB-D sequences and posed RGB-D image folders.

The package is split by concern:

- :mod:`~lookaround_cli.io.folder.layout`: which layout a folder has (a registry: ``tum``,
  ``posed-folder``), how its colour and depth images pair, where its pose file is;
- :mod:`~lookaround_cli.io.folder.pairing`: pairing by stamp, by association file, by order;
- :mod:`~lookaround_cli.io.folder.poses`: pose file formats (a registry: Open3D
  ``trajectory.log``, TUM ``groundtruth.txt``, ``tx ty tz qx qy qz qw`` lines, a folder of 4x4
  matrices, KITTI);
- :mod:`~lookaround_cli.io.folder.intrinsics`, :mod:`~lookaround_cli.io.folder.depth`: camera
  intrinsics and depth decoding;
- :mod:`~lookaround_cli.io.folder.scan`: the frames of a folder with their poses (no image read);
- :mod:`~lookaround_cli.io.folder.reader`: writing them into a dataset.

Every problem is an :class:`~lookaround_cli.errors.InputError` naming the file and what to do.
"""

from lookaround_cli.io.folder.depth import decode_depth, read_depth_file
from lookaround_cli.io.folder.intrinsics import read_folder_intrinsics, read_intrinsics_file
from lookaround_cli.io.folder.layout import LAYOUTS, FolderLayout, detect_folder_layout
from lookaround_cli.io.folder.options import DEPTH_ENCODINGS, FolderOptions
from lookaround_cli.io.folder.pairing import associate_by_stamp
from lookaround_cli.io.folder.poses import POSE_FORMATS, PoseFormat, PoseSamples, pose_format_choices
from lookaround_cli.io.folder.reader import ingest_folder
from lookaround_cli.io.folder.scan import FolderFrame, FolderScan, iter_folder_frames, scan_folder

__all__ = [
    "DEPTH_ENCODINGS", "LAYOUTS", "POSE_FORMATS", "FolderFrame", "FolderLayout", "FolderOptions", "FolderScan",
    "PoseFormat", "PoseSamples", "associate_by_stamp", "decode_depth", "detect_folder_layout", "ingest_folder",
    "iter_folder_frames", "pose_format_choices", "read_depth_file", "read_folder_intrinsics", "read_intrinsics_file",
    "scan_folder",
]
