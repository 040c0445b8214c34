"""Minimal PLY reader/writer that keeps custom vertex and face properties.

Open3D's PLY reader drops per-face properties such as an instance label, which a labelled scan or
a lookaround scene needs; this module reads ``ascii``, ``binary_little_endian`` and
``binary_big_endian`` files with any scalar properties plus the ``vertex_indices`` list, and writes
binary little-endian files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lookaround_cli.errors import InputError

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int", "u4": "uint", "f4": "float", "f8": "double"}


def _parse_header(f, path: Path) -> tuple[str, list[tuple[str, int, list[tuple]]]]:
    if f.readline().strip() != b"ply":
        raise InputError(f"{path}: not a PLY file (no 'ply' magic)")
    fmt = None
    elements: list[tuple[str, int, list[tuple]]] = []
    while True:
        line = f.readline()
        if not line:
            raise InputError(f"{path}: PLY header has no end_header")
        tok = line.decode("ascii", "replace").split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        if tok[0] == "format":
            fmt = tok[1]
        elif tok[0] == "element":
            elements.append((tok[1], int(tok[2]), []))
        elif tok[0] == "property":
            if not elements:
                raise InputError(f"{path}: PLY property before any element")
            if tok[1] == "list":
                if tok[2] not in _TYPES or tok[3] not in _TYPES:
                    raise InputError(f"{path}: unknown PLY type in {line!r}")
                elements[-1][2].append(("list", tok[4], _TYPES[tok[2]], _TYPES[tok[3]]))
            else:
                if tok[1] not in _TYPES:
                    raise InputError(f"{path}: unknown PLY type {tok[1]!r}")
                elements[-1][2].append(("scalar", tok[2], _TYPES[tok[1]]))
        elif tok[0] == "end_header":
            break
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(f"{path}: unsupported PLY format {fmt!r}")
    return fmt, elements


def read_ply(path: Path | str) -> dict[str, dict[str, np.ndarray]]:
    """Read a PLY file.

    Args:
        path: the file.

    Returns:
        ``{element: {property: array}}``; the face list property is returned as an (M, 3) int64
        array under ``"vertex_indices"`` (polygons with more than 3 corners are fan-triangulated,
        and their scalar face properties repeated).

    Raises:
        InputError: on a malformed file.
    """
    path = Path(path)
    with open(path, "rb") as f:
        fmt, elements = _parse_header(f, path)
        body = f.read()
    out: dict[str, dict[str, np.ndarray]] = {}
    if fmt == "ascii":
        toks = body.split()
        pos = 0
        for name, count, props in elements:
            cols: dict[str, list] = {p[1]: [] for p in props}
            for _ in range(count):
                for p in props:
                    if p[0] == "scalar":
                        cols[p[1]].append(float(toks[pos]))
                        pos += 1
                    else:
                        n = int(toks[pos])
                        cols[p[1]].append([int(float(t)) for t in toks[pos + 1:pos + 1 + n]])
                        pos += 1 + n
            out[name] = {}
            for p in props:
                if p[0] == "scalar":
                    out[name][p[1]] = np.asarray(cols[p[1]], dtype=p[2])
                else:
                    out[name][p[1]] = cols[p[1]]  # type: ignore[assignment]
        return _finish(out, path)
    end = "<" if fmt == "binary_little_endian" else ">"
    pos = 0
    for name, count, props in elements:
        if all(p[0] == "scalar" for p in props):
            dt = np.dtype([(p[1], end + p[2]) for p in props])
            arr = np.frombuffer(body, dtype=dt, count=count, offset=pos)
            pos += dt.itemsize * count
            out[name] = {p[1]: arr[p[1]].astype(np.dtype(p[2]).newbyteorder("=")) for p in props}
            continue
        # Fast path: one list property of constant length 3 (triangles), scalars anywhere.
        lists = [p for p in props if p[0] == "list"]
        if len(lists) == 1 and count > 0:
            fields: list[tuple] = []  # numpy structured-dtype fields (name, type[, shape])
            for p in props:
                if p[0] == "scalar":
                    fields.append((p[1], end + p[2]))
                else:
                    fields.append(("_n", end + p[2]))
                    fields.append((p[1], end + p[3], (3,)))
            dt = np.dtype(fields)
            if pos + dt.itemsize * count <= len(body):
                arr = np.frombuffer(body, dtype=dt, count=count, offset=pos)
                if np.all(arr["_n"] == 3):
                    pos += dt.itemsize * count
                    out[name] = {p[1]: arr[p[1]].astype(np.dtype(p[3] if p[0] == "list" else p[2]).newbyteorder("="))
                                 for p in props}
                    continue
        cols = {p[1]: [] for p in props}
        for _ in range(count):
            for p in props:
                if p[0] == "scalar":
                    dt1 = np.dtype(end + p[2])
                    cols[p[1]].append(np.frombuffer(body, dt1, 1, pos)[0])
                    pos += dt1.itemsize
                else:
                    dn, dv = np.dtype(end + p[2]), np.dtype(end + p[3])
                    n = int(np.frombuffer(body, dn, 1, pos)[0])
                    pos += dn.itemsize
                    cols[p[1]].append(np.frombuffer(body, dv, n, pos).astype(np.int64))
                    pos += dv.itemsize * n
        out[name] = {}
        for p in props:
            out[name][p[1]] = np.asarray(cols[p[1]], dtype=p[2]) if p[0] == "scalar" else cols[p[1]]  # type: ignore[assignment]
    return _finish(out, path)


def _finish(out: dict, path: Path) -> dict[str, dict[str, np.ndarray]]:
    face = out.get("face")
    if face is None:
        return out
    key = "vertex_indices" if "vertex_indices" in face else ("vertex_index" if "vertex_index" in face else None)
    if key is None:
        raise InputError(f"{path}: PLY face element has no vertex_indices list")
    polys = face.pop(key)
    if isinstance(polys, np.ndarray) and polys.ndim == 2 and polys.shape[1] == 3:
        face["vertex_indices"] = polys.astype(np.int64)
        return out
    tris, owner = [], []
    for i, p in enumerate(polys):
        p = np.asarray(p, np.int64)
        for k in range(1, len(p) - 1):
            tris.append((p[0], p[k], p[k + 1]))
            owner.append(i)
    owner_a = np.asarray(owner, np.int64)
    for k in list(face):
        face[k] = np.asarray(face[k])[owner_a] if len(owner_a) else np.asarray(face[k])[:0]
    face["vertex_indices"] = np.asarray(tris, np.int64).reshape(-1, 3)
    return out


def write_ply(path: Path | str, vertices: np.ndarray, triangles: np.ndarray,
              vertex_props: dict[str, np.ndarray] | None = None, face_props: dict[str, np.ndarray] | None = None,
              comments: list[str] | None = None) -> None:
    """Write a binary little-endian PLY with extra per-vertex and per-face scalar properties.

    Args:
        path: output file (written as is; wrap in an atomic write when needed).
        vertices: (V, 3) float32 positions.
        triangles: (M, 3) vertex indices.
        vertex_props: name -> (V,) array (e.g. ``red``/``green``/``blue`` uint8).
        face_props: name -> (M,) array (e.g. ``instance`` int32).
        comments: header comment lines.
    """
    v = np.asarray(vertices, np.float32).reshape(-1, 3)
    t = np.asarray(triangles).reshape(-1, 3)
    vp = dict(vertex_props or {})
    fp = dict(face_props or {})
    vdt = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")] + [(k, "<" + np.asarray(a).dtype.str[1:]) for k, a in vp.items()]
    fdt: list[tuple] = [("n", "u1"), ("vertex_indices", "<i4", (3,))] + [(k, "<" + np.asarray(a).dtype.str[1:]) for k, a in fp.items()]
    va = np.empty(len(v), dtype=vdt)
    va["x"], va["y"], va["z"] = v[:, 0], v[:, 1], v[:, 2]
    for k, a in vp.items():
        va[k] = a
    fa = np.empty(len(t), dtype=fdt)
    fa["n"] = 3
    fa["vertex_indices"] = t
    for k, a in fp.items():
        fa[k] = a
    lines = ["ply", "format binary_little_endian 1.0"] + [f"comment {c}" for c in (comments or [])]
    lines.append(f"element vertex {len(v)}")
    lines += [f"property {_NAMES[np.dtype(d[1]).str[1:]]} {d[0]}" for d in vdt]
    lines.append(f"element face {len(t)}")
    lines.append("property list uchar int vertex_indices")
    lines += [f"property {_NAMES[np.dtype(d[1]).str[1:]]} {d[0]}" for d in fdt[2:]]
    lines.append("end_header")
    with open(path, "wb") as f:
        f.write(("\n".join(lines) + "\n").encode("ascii"))
        f.write(va.tobytes())
        f.write(fa.tobytes())
