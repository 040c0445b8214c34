"""Options of a folder ingest (:class:`FolderOptions`), checked against the layout and pose format registries."""

from __future__ import annotations

from dataclasses import dataclass

from lookaround_cli.errors import InputError
from lookaround_cli.io.folder.layout import LAYOUTS
from lookaround_cli.io.folder.poses import pose_format_choices

DEPTH_ENCODINGS = ("scaled", "nyu-disparity", "sun-rotated")


@dataclass
class FolderOptions:
    """How to read an RGB-D folder; every field has an automatic default.

    Attributes:
        layout: ``auto``, ``tum`` or ``posed-folder`` (force a layout instead of detecting it;
            see :mod:`lookaround_cli.io.folder.layout`).
        rgb_dir: colour folder or glob relative to the input folder (default: first of
            ``rgb``, ``color``, ``colour``, ``image``, ``images`` that exists).
        depth_dir: depth folder or glob (default: ``depth`` or ``depths``).
        pose_file: pose file or folder relative to the input (default: ``trajectory.log``,
            ``*/trajectory.log``, ``pose.txt``, ``poses.txt``, ``groundtruth.txt``, ``pose/``).
        pose_format: ``auto`` or a registered pose format (``open3d-log``, ``tum``, ``xyzquat``,
            ``matrix-folder``, ``kitti``; see :mod:`lookaround_cli.io.folder.poses`).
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
        layouts = ("auto", *LAYOUTS)
        if self.layout not in layouts:
            raise InputError(f"folder layout {self.layout!r} unknown; use {', '.join(layouts[:-1])} or {layouts[-1]}")
        if self.pose_format not in pose_format_choices():
            raise InputError(f"pose format {self.pose_format!r} unknown; use one of {', '.join(pose_format_choices())}")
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
            raise InputError("give all four of folder.fx folder.fy folder.cx folder.cy, or none (then an intrinsics file is used)")
        return self
