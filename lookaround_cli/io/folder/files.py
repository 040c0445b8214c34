"""Finding and parsing the small files of a folder input (lists, pose and intrinsics text files).

Every problem is an :class:`~lookaround_cli.errors.InputError` naming the file (and line).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from decimal import Decimal, InvalidOperation
from pathlib import Path

from lookaround_cli.errors import InputError

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".ppm", ".pgm", ".bmp", ".tif", ".tiff")
# Names searched for in an input folder, in order.
RGB_DIR_NAMES = ("rgb", "color", "colour", "image", "images")
DEPTH_DIR_NAMES = ("depth", "depths")
POSE_FILE_NAMES = ("trajectory.log", "*/trajectory.log", "pose.txt", "poses.txt", "groundtruth.txt", "pose")
ASSOCIATION_NAMES = ("rgbd.match", "associations.txt", "association.txt", "associate.txt")


def natural_key(p: Path) -> list:
    """Sort key of a file name with its digit runs compared as numbers (``2.png`` before ``10.png``)."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)]


def seconds_to_ns(text: str, where: str) -> int:
    """A decimal number of seconds as exact integer nanoseconds; ``where`` names the place in errors."""
    try:
        return int((Decimal(text) * 1_000_000_000).to_integral_value())
    except InvalidOperation:
        raise InputError(f"{where}: {text!r} is not a timestamp in seconds") from None


def data_lines(path: Path) -> Iterator[tuple[int, list[str]]]:
    """(1-based line number, tokens) of the non-empty, non-comment lines of a text file.

    ``#`` starts a comment; commas separate tokens like spaces.
    """
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read ({e})") from None
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].replace(",", " ").strip()
        if line:
            yield n, line.split()


def floats(tokens: list[str], path: Path, lineno: int, count: int | None = None) -> list[float]:
    """The tokens of one line as floats, ``count`` of them when given (else an error naming ``folder.pose_format``)."""
    try:
        vals = [float(t) for t in tokens]
    except ValueError:
        raise InputError(f"{path}:{lineno}: expected numbers, got {' '.join(tokens)!r}") from None
    if count is not None and len(vals) != count:
        raise InputError(f"{path}:{lineno}: expected {count} numbers, got {len(vals)}; check folder.pose_format")
    return vals


def is_glob(s: str) -> bool:
    """Whether a user-given name is a glob pattern."""
    return any(c in s for c in "*?[")


def list_images(root: Path, spec: str, what: str) -> tuple[Path | str, list[Path]]:
    """Image files of a folder name or glob, naturally sorted.

    Args:
        root: the input folder (``spec`` is relative to it unless absolute).
        spec: folder name or glob.
        what: ``rgb`` or ``depth`` (names the ``folder.rgb_dir`` / ``folder.depth_dir`` key in errors).

    Returns:
        (where they were listed from, the files).
    """
    if is_glob(spec):
        files = [p for p in (Path(spec).parent.glob(Path(spec).name) if Path(spec).is_absolute() else root.glob(spec))
                 if p.suffix.lower() in IMAGE_EXTS]
        origin: Path | str = spec
    else:
        d = root / spec
        if not d.is_dir():
            raise InputError(f"{d}: {what} folder not found; pass folder.{what}_dir")
        files = [p for p in d.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTS]
        origin = d
    if not files:
        raise InputError(f"{root / spec}: no {what} images ({', '.join(IMAGE_EXTS)}) found; pass folder.{what}_dir")
    return origin, sorted(files, key=natural_key)


def find_dir(root: Path, names: tuple[str, ...]) -> str | None:
    """The first of ``names`` that is a folder in ``root``, or None."""
    for n in names:
        if (root / n).is_dir():
            return n
    return None


def find_file(root: Path, names: tuple[str, ...]) -> Path | None:
    """The first of ``names`` (globs allowed; first match in sorted order) that exists in ``root``, or None."""
    for n in names:
        hits = sorted(root.glob(n)) if is_glob(n) else ([root / n] if (root / n).exists() else [])
        if hits:
            return hits[0]
    return None


def resolve(root: Path, name: str) -> Path:
    """A user-given path: absolute, relative to the working directory if it exists there, else to ``root``."""
    p = Path(name)
    return p if p.is_absolute() or (p.exists() and not (root / p).exists()) else root / p


def relative_name(path: Path, root: Path) -> str:
    """``path`` relative to ``root`` when inside it, else as given (for ``dataset.json``)."""
    return str(path.relative_to(root) if path.is_relative_to(root) else path)
