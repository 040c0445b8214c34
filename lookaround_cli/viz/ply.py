"""Coloured point clouds as binary PLY files (readable by Open3D, MeshLab, CloudCompare)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lookaround_cli.io.atomic import write_bytes_atomic

_PLY_TYPES = {"f4": "float", "f8": "double", "i4": "int", "u4": "uint", "i2": "short", "u2": "ushort", "u1": "uchar", "i1": "char"}


def write_point_ply(path: Path | str, points: np.ndarray, colors: np.ndarray,
                    scalars: dict[str, np.ndarray] | None = None) -> Path:
    """Write points with colours (and optional per-point scalar properties), atomically.

    Args:
        path: output ``.ply``.
        points: (N, 3) positions (m), written as float32.
        colors: (N, 3) uint8 RGB.
        scalars: name -> (N,) values (float32 or int32 in the file), e.g. ``instance``, ``entropy``.

    Returns:
        The path.
    """
    pts = np.asarray(points, np.float32).reshape(-1, 3)
    col = np.asarray(colors, np.uint8).reshape(-1, 3)
    if col.shape[0] != pts.shape[0]:
        raise ValueError(f"{col.shape[0]} colours for {pts.shape[0]} points")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
    extra = {}
    for name, vals in (scalars or {}).items():
        a = np.asarray(vals).reshape(-1)
        if a.shape[0] != pts.shape[0]:
            raise ValueError(f"scalar {name}: {a.shape[0]} values for {pts.shape[0]} points")
        a = a.astype("<i4") if np.issubdtype(a.dtype, np.integer) else a.astype("<f4")
        extra[name] = a
        fields.append((name, a.dtype.str))
    rec = np.empty(pts.shape[0], dtype=fields)
    rec["x"], rec["y"], rec["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    rec["red"], rec["green"], rec["blue"] = col[:, 0], col[:, 1], col[:, 2]
    for name, a in extra.items():
        rec[name] = a
    header = ["ply", "format binary_little_endian 1.0", "comment written by lookaround", f"element vertex {pts.shape[0]}"]
    for name, dt in fields:
        header.append(f"property {_PLY_TYPES[np.dtype(dt).str[1:]]} {name}")
    header.append("end_header")
    data = ("\n".join(header) + "\n").encode("ascii") + rec.tobytes()
    write_bytes_atomic(path, data)
    return Path(path)
