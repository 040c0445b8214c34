"""Pairing the colour and depth images of a folder input: by stamp, by association file, or by order."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.io.folder.files import (
    DEPTH_DIR_NAMES,
    RGB_DIR_NAMES,
    data_lines,
    find_dir,
    list_images,
    resolve,
    seconds_to_ns,
)


@dataclass
class Pair:
    """A colour image, its depth image (None: no match) and its stamp (None: the folder has none)."""

    rgb: Path
    depth: Path | None
    stamp_ns: int | None
    drop_reason: str | None = None


def read_stamped_list(path: Path) -> tuple[np.ndarray, list[Path]]:
    """TUM ``rgb.txt``/``depth.txt``: (N,) int64 stamps and files (relative to the list's folder)."""
    stamps, files = [], []
    for n, tok in data_lines(path):
        if len(tok) < 2:
            raise InputError(f"{path}:{n}: expected 'timestamp filename'")
        stamps.append(seconds_to_ns(tok[0], f"{path}:{n}"))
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


def pair_tum_lists(root: Path, tolerance_s: float, src: dict) -> list[Pair]:
    """Pairs of a TUM folder's ``rgb.txt`` and ``depth.txt`` by nearest stamp within ``tolerance_s`` (s).

    Colour frames without a depth image in the tolerance keep a drop reason. ``src`` (the
    ``dataset.json`` source description) gets the lists and the pairing rule.
    """
    rgb_ns, rgb_files = read_stamped_list(root / "rgb.txt")
    depth_ns, depth_files = read_stamped_list(root / "depth.txt")
    match = associate_by_stamp(rgb_ns, depth_ns, int(round(tolerance_s * 1e9)))
    src.update(rgb="rgb.txt", depth="depth.txt", association=f"nearest stamp within {tolerance_s * 1e3:g} ms")
    reason = f"no depth within {tolerance_s * 1e3:g} ms"
    return [Pair(f, depth_files[m] if m >= 0 else None, int(t), None if m >= 0 else reason)
            for f, t, m in zip(rgb_files, rgb_ns, match)]


def _looks_depth(token: str) -> bool:
    parts = [p.lower() for p in Path(token).parts]
    return any(p in DEPTH_DIR_NAMES for p in parts[:-1]) or "depth" in parts[-1]


def read_association(path: Path, root: Path) -> list[Pair]:
    """Pairs from an association file: ``depth colour`` (Open3D ``rgbd.match``) or ``t rgb t depth``.

    Either column order is accepted; the depth column is the one whose path looks like depth.
    """
    pairs = []
    for n, tok in data_lines(path):
        if len(tok) == 2:
            depth, rgb = tok
            if _looks_depth(rgb) and not _looks_depth(depth):
                depth, rgb = rgb, depth
            stamp = None
        elif len(tok) == 4:
            t_rgb, rgb, t_depth, depth = tok
            if _looks_depth(rgb) and not _looks_depth(depth):
                t_rgb, rgb, t_depth, depth = t_depth, depth, t_rgb, rgb
            stamp = seconds_to_ns(t_rgb, f"{path}:{n}")
        else:
            raise InputError(f"{path}:{n}: expected 'depth colour' or 't colour t depth', got {len(tok)} fields")
        files = []
        for name in (rgb, depth):
            p = resolve(path.parent, name)
            if not p.exists() and (root / name).exists():
                p = root / name
            if not p.is_file():
                raise InputError(f"{path}:{n}: {p} does not exist; fix the association file")
            files.append(p)
        pairs.append(Pair(files[0], files[1], stamp))
    if not pairs:
        raise InputError(f"{path}: association file lists no pairs")
    return pairs


def _stamps_from_names(files: list[Path]) -> list[int] | None:
    """Stamps from names like ``1305031102.175304.png`` (TUM style), or None if not all have one."""
    pat = re.compile(r"^\d+\.\d+$")
    if files and all(pat.match(f.stem) for f in files):
        return [seconds_to_ns(f.stem, str(f)) for f in files]
    return None


def pair_sorted_dirs(root: Path, rgb_dir: str | None, depth_dir: str | None, src: dict) -> list[Pair]:
    """Pairs of a colour and a depth image folder (or globs) by sorted order.

    Args:
        root: the input folder.
        rgb_dir, depth_dir: folder names or globs (None: the first known name that exists).
        src: the ``dataset.json`` source description (gets the folders and the pairing rule).

    Raises:
        InputError: a folder is missing or empty, or the counts differ.
    """
    rgb_spec = rgb_dir or find_dir(root, RGB_DIR_NAMES)
    depth_spec = depth_dir or find_dir(root, DEPTH_DIR_NAMES)
    if rgb_spec is None or depth_spec is None:
        raise InputError(f"{root}: no {'colour' if rgb_spec is None else 'depth'} folder "
                         f"({'/'.join(RGB_DIR_NAMES if rgb_spec is None else DEPTH_DIR_NAMES)}); pass folder.rgb_dir/folder.depth_dir")
    rgb_origin, rgb_files = list_images(root, rgb_spec, "rgb")
    depth_origin, depth_files = list_images(root, depth_spec, "depth")
    src.update(rgb=str(rgb_spec), depth=str(depth_spec), association="sorted order")
    if len(rgb_files) != len(depth_files):
        raise InputError(f"{root}: {len(rgb_files)} colour images in {rgb_origin} but {len(depth_files)} depth images in "
                         f"{depth_origin}; add an rgbd.match file ('depth colour' per line) or pass folder.association FILE to say how they pair")
    named = _stamps_from_names(rgb_files)
    stamps: list[int | None] = list(named) if named else [None] * len(rgb_files)
    return [Pair(r, d, s) for r, d, s in zip(rgb_files, depth_files, stamps)]
