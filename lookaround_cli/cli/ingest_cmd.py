"""``lookaround ingest``: argument handling only (the work is in ``lookaround_cli.io.ingest``)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from lookaround_cli.cli.app import app, on_interrupt
from lookaround_cli.cli.progress import console, progress_bar
from lookaround_cli.config_file import load_config_file
from lookaround_cli.config_override import override
from lookaround_cli.errors import InputError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io.formats import ALL_FORMATS
from lookaround_cli.io.folder.poses import pose_format_choices
from lookaround_cli.io.log_ingest import LogIngestConfig
from lookaround_cli.io.topic_select import TopicOverrides


def _intrinsics(fx, fy, cx, cy, width, height) -> Intrinsics | None:
    vals = [fx, fy, cx, cy]
    if all(v is None for v in vals):
        return None
    if any(v is None for v in vals) or width is None or height is None:
        raise InputError("--fx/--fy/--cx/--cy need all four values and --width/--height")
    return Intrinsics(fx, fy, cx, cy, width, height).validate("--fx/--fy/--cx/--cy")


@app.command(no_args_is_help=True)
def ingest(
    sources: list[Path] = typer.Argument(..., help="Logs or folders: .bag (several are merged), ROS 2 bag folder, .db3, .mcap, TUM or posed RGB-D folder."),
    out: Path = typer.Option(..., "--out", "-o", help="Output dataset folder."),
    fmt: Optional[str] = typer.Option(None, "--format", help=f"Input format, detected when omitted: {', '.join(ALL_FORMATS)}."),
    rgb_topic: Optional[str] = typer.Option(None, help="Colour image topic."),
    depth_topic: Optional[str] = typer.Option(None, help="Depth image topic (registered to colour)."),
    info_topic: Optional[str] = typer.Option(None, help="CameraInfo / CameraCalibration topic of the colour camera."),
    pose_source: Optional[str] = typer.Option(None, help="'tf' or an Odometry / PoseStamped topic."),
    topic_map: Optional[Path] = typer.Option(None, help="File with rgb/depth/info/pose_source keys (JSON or 'key: value' lines)."),
    fixed_frame: Optional[str] = typer.Option(None, help="World frame for TF poses (default: root of the camera's TF tree)."),
    camera_frame: Optional[str] = typer.Option(None, help="Camera TF frame (default: the images' header frame_id)."),
    pose_frame: Optional[str] = typer.Option(None, help="Body frame a PoseStamped topic gives the pose of (default: top of the camera's static TF chain)."),
    sync_tolerance: float = typer.Option(5.0, help="Max colour/depth stamp difference in ms."),
    tf_max_gap: Optional[float] = typer.Option(None, help="Do not interpolate across TF gaps longer than this (s)."),
    static_tf_topic: Optional[list[str]] = typer.Option(None, "--static-tf-topic", help="A transform topic whose transforms are static (valid at every stamp) though its name lacks 'static'. Repeatable."),
    stride: int = typer.Option(1, min=1, help="Keep every n-th frame."),
    start: Optional[float] = typer.Option(None, help="Skip frames before this many seconds after the first image."),
    end: Optional[float] = typer.Option(None, help="Stop at this many seconds after the first image."),
    max_frames: Optional[int] = typer.Option(None, min=1, help="Stop after this many frames."),
    episode: Optional[str] = typer.Option(None, help="Episode name (default: the input's name)."),
    intrinsics: Optional[Path] = typer.Option(None, help="Intrinsics file (JSON {fx,fy,cx,cy,width,height}, Open3D camera JSON, 3x3 text)."),
    fx: Optional[float] = typer.Option(None, help="Focal length x (px)."),
    fy: Optional[float] = typer.Option(None, help="Focal length y (px)."),
    cx: Optional[float] = typer.Option(None, help="Principal point x (px)."),
    cy: Optional[float] = typer.Option(None, help="Principal point y (px)."),
    width: Optional[int] = typer.Option(None, help="Image width for --fx.. (px)."),
    height: Optional[int] = typer.Option(None, help="Image height for --fx.. (px)."),
    no_undistort: bool = typer.Option(False, "--no-undistort", help="Ignore distortion coefficients instead of removing them."),
    rgb_format: str = typer.Option("jpg", help="Colour image format in the dataset: jpg or png."),
    depth_png_level: int = typer.Option(1, min=0, max=9, help="zlib level of depth PNGs (0 = uncompressed, fastest)."),
    workers: int = typer.Option(2, min=1, help="Encoder threads."),
    depth_scale: Optional[float] = typer.Option(None, help="Folders: depth units per metre (1000 = mm; TUM 5000)."),
    depth_encoding: str = typer.Option("scaled", help="Folders: scaled | nyu-disparity | sun-rotated."),
    pose_file: Optional[str] = typer.Option(None, help="Folders: pose file or folder (auto-detected)."),
    pose_format: str = typer.Option("auto", help=f"Folders: {' | '.join(pose_format_choices())}."),
    pose_convention: str = typer.Option("cv", help="Folders: camera axes of the poses, cv (OpenCV) or gl (OpenGL/Habitat)."),
    invert_poses: bool = typer.Option(False, help="Folders: the pose file holds world-to-camera transforms."),
    rgb_dir: Optional[str] = typer.Option(None, help="Folders: colour image folder or glob."),
    depth_dir: Optional[str] = typer.Option(None, help="Folders: depth image folder or glob."),
    frame_rate: float = typer.Option(30.0, help="Folders without stamps: frame rate used to make stamps (Hz)."),
    association: Optional[str] = typer.Option(None, help="Folders: association file pairing depth and colour (rgbd.match / associations.txt)."),
    first_frame: int = typer.Option(0, min=0, help="Folders: first frame index to ingest."),
    last_frame: Optional[int] = typer.Option(None, min=1, help="Folders: stop before this frame index."),
    check_poses: bool = typer.Option(False, "--check-poses", help="After ingest, report how well the poses make the depth consistent."),
    config: Optional[Path] = typer.Option(None, help="TOML/JSON file with ingest options (section [ingest]); CLI options win."),
    overwrite: bool = typer.Option(False, help="Replace an existing output folder."),
) -> None:
    """Convert robot logs or RGB-D folders into a lookaround dataset."""
    from lookaround_cli.io.folder import FolderOptions
    from lookaround_cli.io.ingest import IngestRequest, run_ingest
    from lookaround_cli.io.output_dir import check_not_input

    check_not_input(out, [*sources, intrinsics, topic_map, config])
    file_cfg = load_config_file(config, "ingest")
    topic_keys = {"rgb_topic": "rgb", "depth_topic": "depth", "info_topic": "info", "pose_source": "pose_source"}
    file_topics = override(TopicOverrides(), {v: file_cfg.pop(k) for k, v in topic_keys.items() if k in file_cfg}, str(config))
    folder_fields = set(FolderOptions.__dataclass_fields__)
    file_folder = {k: file_cfg.pop(k) for k in list(file_cfg) if k in folder_fields and k not in LogIngestConfig.__dataclass_fields__}
    log_cfg = override(LogIngestConfig(), file_cfg, str(config))
    cli_log = dict(sync_tolerance_ms=sync_tolerance, stride=stride, start_s=start, end_s=end, max_frames=max_frames,
                   episode=episode, fixed_frame=fixed_frame, camera_frame=camera_frame, pose_frame=pose_frame,
                   tf_max_gap_s=tf_max_gap, undistort=not no_undistort, rgb_format=rgb_format,
                   depth_png_level=depth_png_level, workers=workers, static_tf_topics=tuple(static_tf_topic or ()))
    defaults = LogIngestConfig()  # CLI wins over the file only where the user changed the default
    log_cfg = override(log_cfg, {k: v for k, v in cli_log.items() if v != getattr(defaults, k)}, "options")
    if rgb_format not in ("jpg", "png"):
        raise InputError(f"--rgb-format must be jpg or png, got {rgb_format!r}")
    from lookaround_cli.io.formats import FOLDER_FORMATS, detect_formats

    kind = fmt or detect_formats(list(sources))
    if kind not in FOLDER_FORMATS:  # folders read their intrinsics themselves (image size from the files)
        user_intr = _intrinsics(fx, fy, cx, cy, width, height)
        if intrinsics is not None:
            from lookaround_cli.io.folder import read_intrinsics_file

            user_intr = read_intrinsics_file(intrinsics, width, height)
        if user_intr is not None:
            log_cfg = override(log_cfg, {"intrinsics": user_intr}, "options")
    elif start is not None or end is not None:
        raise InputError("--start/--end (seconds) apply to logs; for folders use --first-frame/--last-frame")

    overrides = TopicOverrides(rgb_topic, depth_topic, info_topic, pose_source)
    if topic_map is not None:
        overrides = overrides.merged(TopicOverrides.from_file(topic_map))
    overrides = overrides.merged(file_topics)

    folder = override(FolderOptions(), file_folder, str(config))
    cli_folder = dict(depth_scale=depth_scale, depth_encoding=depth_encoding, pose_file=pose_file, pose_format=pose_format,
                      pose_convention=pose_convention, invert_poses=invert_poses, rgb_dir=rgb_dir, depth_dir=depth_dir,
                      frame_rate=frame_rate, intrinsics_file=str(intrinsics) if intrinsics else None,
                      fx=fx, fy=fy, cx=cx, cy=cy, association=association)
    fdefaults = FolderOptions()
    folder = override(folder, {k: v for k, v in cli_folder.items() if v != getattr(fdefaults, k)}, "options")

    req = IngestRequest(sources=list(sources), out=out, fmt=kind, overrides=overrides, log=log_cfg, folder=folder,
                        overwrite=overwrite, first_frame=first_frame, last_frame=last_frame)
    on_interrupt(f"nothing was written to {out} (the partial output was removed"
                 f"{'; the existing dataset there is unchanged' if Path(out).exists() else ''}); rerun the command to ingest again")
    with progress_bar("ingest") as update:
        result = run_ingest(req, progress=update)
    on_interrupt(f"the dataset {result.out} is complete; only the summary or the pose check was cut short")
    _print_summary(result)
    if check_poses:
        from lookaround_cli.geometry.consistency import check_pose_consistency
        from lookaround_cli.io.dataset import Dataset

        check = check_pose_consistency(Dataset(result.out))
        console.print(f"[bold]pose check[/]: {check.summary()}")


def _print_summary(result) -> None:
    s = result.stats
    t = Table(title=f"ingest → {result.out}", show_header=False)
    t.add_column("item")
    t.add_column("value", overflow="fold")
    for note in result.notes:
        t.add_row("source", note)
    t.add_row("frames written", str(s.get("written")))
    for reason, n in (s.get("dropped") or {}).items():
        t.add_row("dropped", f"{n}: {reason}")
    if s.get("first_stamp_ns") is not None and s.get("last_stamp_ns") is not None:
        t.add_row("time span", f"{(s['last_stamp_ns'] - s['first_stamp_ns']) * 1e-9:.2f} s")
    t.add_row("path length", f"{s.get('path_length_m', 0):.2f} m")
    if s.get("depth_min_m") is not None:
        t.add_row("depth range", f"{s['depth_min_m']:.2f} – {s['depth_max_m']:.2f} m (median {s.get('depth_median_m') or 0:.2f} m)")
    console.print(t)
    for w in s.get("warnings", []) or []:
        console.print(f"[yellow]warning:[/] {w}", highlight=False, soft_wrap=True)
    # The checks `lookaround info` makes (depth scale, static poses, gaps...), said now, not later.
    from lookaround_cli.io.dataset import Dataset
    from lookaround_cli.io.dataset_info import dataset_warnings, summarize_dataset

    for w in dataset_warnings(summarize_dataset(Dataset(result.out))):
        if w not in (s.get("warnings") or []):
            console.print(f"[yellow]warning:[/] {w}", highlight=False, soft_wrap=True)
