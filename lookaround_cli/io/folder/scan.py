"""Scanning a folder input: its frames with their depth files and poses, before any image is read.

Poses are read as camera-to-world, OpenCV camera axes, unless the options say otherwise
(``invert_poses``, ``pose_convention="gl"``). The world frame is left as the file gives it: the
options record whether it is z-up, nothing is guessed. Stamped poses (TUM) are interpolated at
the colour stamp (translation linearly, rotation by slerp) and never extrapolated.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.geometry import se3
from lookaround_cli.io.folder.files import relative_name
from lookaround_cli.io.folder.layout import choose_layout, find_pose_source, pair_frames
from lookaround_cli.io.folder.options import FolderOptions
from lookaround_cli.io.folder.pairing import Pair
from lookaround_cli.io.folder.poses import POSE_FORMATS, sniff_pose_format

PoseResult = tuple[np.ndarray | None, str | None]  # (pose or None, drop reason)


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


def _attach_poses(pairs: list[Pair], stamps: np.ndarray, synthetic: bool, pose_path: Path, fmt: str,
                  opts: FolderOptions, root: Path, pairs_desc: str) -> list[PoseResult]:
    """(pose or None, drop reason) for each pair; ``pairs_desc`` names where the pairs came from."""
    pose_format = POSE_FORMATS[fmt]
    if pose_format.stamped and synthetic:
        raise InputError(f"{pose_path}: poses are stamped but the colour frames have no stamps; use a TUM folder "
                         f"(rgb.txt) or an association file with stamps")
    if pose_format.folder != pose_path.is_dir():
        want, got = ("a folder", "a file") if pose_format.folder else ("a file", "a folder")
        raise InputError(f"{pose_path}: pose format {fmt} reads {want} of poses but this is {got}; choose the pose "
                         f"format of this path or give the poses' {want[2:]} as the pose file")
    samples = pose_format.read(pose_path, [pr.rgb.stem for pr in pairs])
    if pose_format.stamped:
        assert samples.stamps_ns is not None, f"pose format {fmt} is stamped but its reader gave no stamps"
        return _interpolate_poses(stamps, samples.stamps_ns, np.asarray(samples.poses), opts)
    _check_counts(root, pairs, len(samples.poses), pose_path, pairs_desc)
    out: list[PoseResult] = []
    for T in samples.poses:
        if _pose_ok(T):
            out.append((_convert_pose(T, opts), None))
        else:
            out.append((None, "invalid pose (non-finite or not a rotation)"))
    return out


def _check_counts(root: Path, pairs: list[Pair], n_poses: int, pose_path: Path, pairs_desc: str) -> None:
    if n_poses == len(pairs):
        return
    raise InputError(f"{root}: {len(pairs)} {pairs_desc} but {n_poses} poses in {pose_path}; the counts must agree "
                     f"(one pose per frame pair; an rgbd.match / folder.association FILE says which colour and depth images make the frames)")


def _interpolate_poses(stamps: np.ndarray, gt_ns: np.ndarray, gt: np.ndarray,
                       opts: FolderOptions) -> list[PoseResult]:
    out: list[PoseResult] = [(None, "no pose (outside the groundtruth time span)")] * len(stamps)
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
    layout = choose_layout(root, opts)
    src: dict = {"type": "folder", "layout": layout.name, "path": str(root)}
    pairs = pair_frames(root, layout, opts, src)
    if src.get("association_file"):
        pairs_desc = f"frames in the association file {src['association_file']}"
    else:
        pairs_desc = f"colour/depth image pairs in {src.get('rgb')} and {src.get('depth')}"
    synthetic = any(p.stamp_ns is None for p in pairs)
    if synthetic:
        stamps = np.rint(np.arange(len(pairs)) * (1e9 / opts.frame_rate)).astype(np.int64)
    else:
        stamps = np.asarray([p.stamp_ns for p in pairs], dtype=np.int64)
    pose_path = find_pose_source(root, layout, opts)
    fmt = opts.pose_format if opts.pose_format != "auto" else sniff_pose_format(pose_path)
    poses = _attach_poses(pairs, stamps, synthetic, pose_path, fmt, opts, root, pairs_desc)
    depth_scale = opts.depth_scale or layout.depth_scale
    frames = [
        FolderFrame(int(t), p.rgb, p.depth, T, i, p.drop_reason or reason)
        for i, (p, t, (T, reason)) in enumerate(zip(pairs, stamps, poses))
    ]
    src.update(
        poses=relative_name(pose_path, root),
        pose_format=fmt, pose_convention=opts.pose_convention, poses_inverted=opts.invert_poses,
        pose_meaning="T_world_cam (camera-to-world)", world_up="z" if opts.world_z_up else "as given (not z-up)",
        depth_encoding=opts.depth_encoding, depth_scale=depth_scale,
        stamps="synthesised at %g Hz" % opts.frame_rate if synthetic else "from the input",
    )
    return FolderScan(root, layout.name, frames, src, depth_scale, synthetic)


def iter_folder_frames(path: Path | str, opts: FolderOptions | None = None) -> Iterator[FolderFrame]:
    """Iterate the frames of a folder input (see :func:`scan_folder`), including those without a pose."""
    yield from scan_folder(path, opts).frames
