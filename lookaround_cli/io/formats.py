"""Input format detection (from path and file header) and opening of log readers."""

from __future__ import annotations

from pathlib import Path

from lookaround_cli.errors import InputError

LOG_FORMATS = ("rosbag1", "rosbag2", "mcap")
FOLDER_FORMATS = ("tum", "folder")
ALL_FORMATS = (*LOG_FORMATS, *FOLDER_FORMATS, "dataset")

_ROSBAG1_MAGIC = b"#ROSBAG V2.0"
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_SQLITE_MAGIC = b"SQLite format 3\x00"


def _head(path: Path, n: int = 16) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read(n)
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None


def detect_format(path: Path | str) -> str:
    """Detect the input format of one path.

    Returns:
        ``rosbag1`` (ROS 1 .bag), ``rosbag2`` (ROS 2 bag directory, bare .db3, or .mcap with the
        ``ros2`` profile), ``mcap`` (MCAP of another profile: Foxglove schemas), ``tum`` (TUM RGB-D
        folder), ``folder`` (posed RGB-D image folders) or ``dataset`` (a canonical dataset).

    Raises:
        InputError: the path does not exist or is of no known format.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file or directory")
    if path.is_dir():
        if (path / "dataset.json").is_file():
            return "dataset"
        if (path / "metadata.yaml").is_file() or any(path.glob("*.db3")) or any(path.glob("*.mcap")):
            mcaps = sorted(path.glob("*.mcap"))
            if not (path / "metadata.yaml").is_file() and mcaps and _mcap_profile(mcaps[0]) != "ros2":
                return "mcap"
            return "rosbag2"
        from lookaround_cli.io.folder import detect_folder_layout

        layout = detect_folder_layout(path)
        if layout == "tum":
            return "tum"
        if layout is not None:
            return "folder"
        raise InputError(f"{path}: folder is not a ROS 2 bag (no metadata.yaml), a TUM RGB-D folder (rgb.txt/depth.txt) "
                         "or a posed RGB-D folder (colour + depth image folders); pass `fmt` to say what it is")
    head = _head(path)
    if not head and path.is_file():
        raise InputError(f"{path}: file is empty (0 bytes); was the recording interrupted or the copy incomplete?")
    if head.startswith(_ROSBAG1_MAGIC):
        return "rosbag1"
    if head.startswith(_MCAP_MAGIC):
        return "rosbag2" if _mcap_profile(path) == "ros2" else "mcap"
    if head.startswith(_SQLITE_MAGIC):
        return "rosbag2"
    if path.suffix == ".bag":
        raise InputError(f"{path}: not a ROS 1 bag (bad header {head[:12]!r}); is the file complete? try `rosbag reindex`")
    if path.suffix in (".mcap", ".db3"):
        raise InputError(f"{path}: file header is not {'MCAP' if path.suffix == '.mcap' else 'SQLite'}; the file is damaged or truncated")
    raise InputError(f"{path}: unknown input format (expected .bag, .mcap, .db3, a ROS 2 bag folder, a TUM or posed RGB-D folder); pass `fmt`")


def _mcap_profile(path: Path) -> str:
    from lookaround_cli.io.foxglove_reader import mcap_profile

    return mcap_profile(path)


def detect_formats(paths: list[Path]) -> str:
    """Detect one format for several inputs (they must agree)."""
    fmts = {detect_format(p) for p in paths}
    if len(fmts) > 1:
        raise InputError(f"inputs mix formats ({', '.join(sorted(fmts))}); ingest them separately")
    fmt = fmts.pop()
    if len(paths) > 1 and fmt not in ("rosbag1", "rosbag2"):
        raise InputError(f"several inputs are only merged for ROS bags; got {len(paths)} of format {fmt}")
    return fmt


def open_log(paths: list[Path], fmt: str):
    """Open a log reader (a :class:`~lookaround_cli.io.messages.LogReader`) for ``fmt``."""
    if fmt in ("rosbag1", "rosbag2"):
        from lookaround_cli.io.rosbag_reader import RosbagReader

        return RosbagReader(paths)
    if fmt == "mcap":
        from lookaround_cli.io.foxglove_reader import FoxgloveMcapReader

        if len(paths) != 1:
            raise InputError("Foxglove MCAP: give one file at a time")
        p = paths[0]
        if p.is_dir():
            p = sorted(p.glob("*.mcap"))[0]
        return FoxgloveMcapReader(p)
    raise InputError(f"format {fmt!r} is not a log format")
