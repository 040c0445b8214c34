"""COCO helpers shared by the simulator, pseudo-labelling and evaluation.

Masks are (H, W) bool arrays; RLEs are pycocotools-compatible dicts ``{"size": [H, W], "counts":
str}`` with *compressed* counts stored as a ``str`` (JSON-ready). Encoding uses
``faster_coco_eval``'s mask utilities when they are importable and otherwise an own
implementation of the same format (column-major run lengths, LEB128-like text encoding), so both
give byte-identical strings. Boxes are ``[x, y, w, h]`` in pixels with the COCO convention that a
one-pixel mask has ``w = h = 1``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lookaround_cli.classes import DEFAULT_TASK_CLASSES, coco_categories
from lookaround_cli.errors import InputError
from lookaround_cli.io.atomic import write_json_atomic

try:  # pragma: no cover - exercised when the package is installed (it is a dependency)
    from faster_coco_eval.core import mask as _fce_mask
except Exception:  # pragma: no cover
    _fce_mask = None


# ----------------------------------------------------------------------------- own RLE codec
def _counts_from_mask(mask: np.ndarray) -> list[int]:
    """Column-major run lengths, starting with a run of zeros (possibly empty)."""
    flat = np.asarray(mask, bool).ravel(order="F")
    if flat.size == 0:
        return [0]
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    edges = np.concatenate([[0], change, [flat.size]])
    runs = np.diff(edges).tolist()
    if flat[0]:
        runs = [0] + runs
    return runs


def _encode_counts(counts: Sequence[int]) -> str:
    """pycocotools' compressed RLE string of run lengths."""
    out = bytearray()
    for i, c in enumerate(counts):
        x = int(c)
        if i > 2:
            x -= int(counts[i - 2])
        more = True
        while more:
            ch = x & 0x1F
            x >>= 5
            more = (x != -1) if (ch & 0x10) else (x != 0)
            if more:
                ch |= 0x20
            out.append(ch + 48)
    return out.decode("ascii")


def _decode_counts(s: str | bytes) -> list[int]:
    """Inverse of :func:`_encode_counts`."""
    data = s.encode("ascii") if isinstance(s, str) else bytes(s)
    counts: list[int] = []
    p = 0
    while p < len(data):
        x, k, more = 0, 0, True
        while more:
            c = data[p] - 48
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            p += 1
            k += 1
            if not more and (c & 0x10):
                x |= -1 << (5 * k)
        if len(counts) > 2:
            x += counts[-2]
        counts.append(x)
    return counts


# ----------------------------------------------------------------------------- masks and RLEs
def mask_to_rle(mask: np.ndarray) -> dict:
    """Encode an (H, W) bool mask as a compressed RLE with ``str`` counts."""
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {m.shape}")
    h, w = m.shape
    if _fce_mask is not None:
        r = _fce_mask.encode(np.asfortranarray(m.astype(np.uint8)))
        counts = r["counts"]
        return {"size": [int(h), int(w)], "counts": counts.decode("ascii") if isinstance(counts, bytes) else str(counts)}
    return {"size": [int(h), int(w)], "counts": _encode_counts(_counts_from_mask(m))}


def masks_to_rles(masks: np.ndarray) -> list[dict]:
    """Encode (N, H, W) bool masks; returns N RLEs."""
    return [mask_to_rle(m) for m in np.asarray(masks)]


def rle_to_mask(rle: dict) -> np.ndarray:
    """Decode an RLE (compressed ``str``/``bytes`` counts, or uncompressed list counts) to (H, W) bool.

    Raises:
        InputError: if the RLE is malformed.
    """
    try:
        h, w = (int(v) for v in rle["size"])
        counts = rle["counts"]
    except (KeyError, TypeError, ValueError):
        raise InputError(f"malformed RLE {str(rle)[:80]}: needs 'size' [H, W] and 'counts'") from None
    runs = list(counts) if isinstance(counts, list) else _decode_counts(counts)
    if sum(runs) != h * w:
        raise InputError(f"malformed RLE: run lengths sum to {sum(runs)}, expected {h}*{w}={h * w}")
    vals = np.zeros(len(runs), bool)
    vals[1::2] = True
    flat = np.repeat(vals, runs)
    return flat.reshape((w, h)).T.copy()


def rle_area(rle: dict) -> int:
    """Number of foreground pixels of an RLE."""
    counts = rle["counts"]
    runs = list(counts) if isinstance(counts, list) else _decode_counts(counts)
    return int(sum(runs[1::2]))


def bbox_from_mask(mask: np.ndarray) -> list[float]:
    """Tight COCO box ``[x, y, w, h]`` (px) of an (H, W) bool mask; zeros for an empty mask."""
    m = np.asarray(mask, bool)
    rows = np.flatnonzero(m.any(axis=1))
    if not len(rows):
        return [0.0, 0.0, 0.0, 0.0]
    cols = np.flatnonzero(m.any(axis=0))
    return [float(cols[0]), float(rows[0]), float(cols[-1] - cols[0] + 1), float(rows[-1] - rows[0] + 1)]


def rle_to_bbox(rle: dict) -> list[float]:
    """Tight COCO box of an RLE."""
    return bbox_from_mask(rle_to_mask(rle))


# ----------------------------------------------------------------------------- COCO documents
def make_image(image_id: int, width: int, height: int, file_name: str = "", **extra: Any) -> dict:
    """A COCO ``images[]`` entry (extra keys such as ``stamp_ns`` are kept)."""
    d = {"id": int(image_id), "width": int(width), "height": int(height), "file_name": str(file_name)}
    d.update(extra)
    return d


def make_annotation(ann_id: int, image_id: int, category_id: int, mask: np.ndarray | None = None,
                    rle: dict | None = None, bbox: Sequence[float] | None = None, **extra: Any) -> dict:
    """A COCO ``annotations[]`` entry from a mask (or an RLE, or only a box).

    Args:
        ann_id: annotation id (unique in the file).
        image_id: the image's id.
        category_id: 1..K.
        mask: (H, W) bool mask; its RLE, tight box and area are filled in.
        rle: an RLE instead of ``mask``.
        bbox: an explicit box ``[x, y, w, h]`` (default: the mask's tight box).
        extra: further keys (``instance_id``, ``score``, ``class_probs``...).
    """
    ann: dict[str, Any] = {"id": int(ann_id), "image_id": int(image_id), "category_id": int(category_id), "iscrowd": 0}
    if mask is not None:
        m = np.asarray(mask, bool)
        rle = mask_to_rle(m)
        ann["area"] = float(m.sum())
        ann["bbox"] = [float(v) for v in (bbox if bbox is not None else bbox_from_mask(m))]
    elif rle is not None:
        ann["area"] = float(rle_area(rle))
        ann["bbox"] = [float(v) for v in (bbox if bbox is not None else rle_to_bbox(rle))]
    elif bbox is not None:
        ann["bbox"] = [float(v) for v in bbox]
        ann["area"] = float(bbox[2] * bbox[3])
    else:
        raise ValueError("make_annotation needs a mask, an RLE or a box")
    if rle is not None:
        ann["segmentation"] = rle
    ann.update(extra)
    return ann


def make_coco(images: list[dict], annotations: list[dict], classes: Sequence[str] = DEFAULT_TASK_CLASSES,
              info: dict | None = None) -> dict:
    """A COCO document with ``categories`` from the task classes (ids 1..K)."""
    return {"info": dict(info or {}), "images": list(images), "annotations": list(annotations),
            "categories": coco_categories(tuple(classes))}


def annotations_from_instances(instance_map: np.ndarray, instance_class: dict[int, int] | np.ndarray, image_id: int,
                               first_ann_id: int = 1, min_area_px: int = 1, **extra: Any) -> list[dict]:
    """One annotation per labelled instance visible in an instance-id image.

    Args:
        instance_map: (H, W) int instance ids (0 = none).
        instance_class: instance id -> category id (0 = background, skipped); a dict or a lookup array.
        image_id: the image's id.
        first_ann_id: id of the first annotation.
        min_area_px: instances with fewer visible pixels are skipped.
        extra: keys added to every annotation.

    Returns:
        Annotations (with ``instance_id``) ordered by instance id.
    """
    ids, counts = np.unique(instance_map, return_counts=True)
    out = []
    aid = first_ann_id
    for i, n in zip(ids.tolist(), counts.tolist()):
        if i <= 0 or n < min_area_px:
            continue
        if isinstance(instance_class, dict):
            cat = int(instance_class.get(i, 0))
        else:
            cat = int(instance_class[i]) if i < len(instance_class) else 0
        if cat <= 0:
            continue
        out.append(make_annotation(aid, image_id, cat, mask=instance_map == i, instance_id=int(i), **extra))
        aid += 1
    return out


def validate_coco(coco: Any, where: str = "COCO file") -> dict:
    """Check the structure of a COCO document.

    Raises:
        InputError: naming the first problem.
    """
    if not isinstance(coco, dict):
        raise InputError(f"{where}: top level must be a JSON object")
    for key in ("images", "annotations", "categories"):
        if not isinstance(coco.get(key), list):
            raise InputError(f"{where}: missing list '{key}'")
    img_ids = [im.get("id") for im in coco["images"]]
    if len(set(img_ids)) != len(img_ids):
        raise InputError(f"{where}: duplicate image ids")
    cat_ids = {c.get("id") for c in coco["categories"]}
    known = set(img_ids)
    for a in coco["annotations"]:
        if a.get("image_id") not in known:
            raise InputError(f"{where}: annotation {a.get('id')} refers to unknown image {a.get('image_id')}")
        if a.get("category_id") not in cat_ids:
            raise InputError(f"{where}: annotation {a.get('id')} has unknown category {a.get('category_id')}")
    return coco


def read_json(path: Path | str, what: str) -> Any:
    """The JSON document in ``path``, with one-line errors naming the file.

    Args:
        path: the file.
        what: what the file is, for messages (``"COCO file"``, ``"predictions file"``).

    Raises:
        InputError: the file is missing, not text, or not valid JSON.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: {what} not found")
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise InputError(f"{p}: {what} is invalid JSON ({e})") from None
    except UnicodeDecodeError:
        raise InputError(f"{p}: {what} is not a JSON text file") from None


def load_coco(path: Path | str) -> dict:
    """Read and validate a COCO JSON file.

    Raises:
        InputError: if the file is missing, not JSON or not COCO.
    """
    return validate_coco(read_json(path, "COCO file"), str(path))


def save_coco(path: Path | str, coco: dict) -> None:
    """Write a COCO document atomically (compact JSON)."""
    write_json_atomic(path, coco, indent=None)


def index_by_image(coco: dict) -> dict[int, list[dict]]:
    """image id -> its annotations."""
    out: dict[int, list[dict]] = {int(im["id"]): [] for im in coco["images"]}
    for a in coco["annotations"]:
        out.setdefault(int(a["image_id"]), []).append(a)
    return out


def renumber_annotations(annotations: Iterable[dict], start: int = 1) -> list[dict]:
    """Copies of the annotations with consecutive ids from ``start``."""
    return [dict(a, id=start + k) for k, a in enumerate(annotations)]


# ----------------------------------------------------------------------------- batch decoding (detector)
def rles_to_masks(rles: Sequence[dict], height: int, width: int) -> np.ndarray:
    """Decode N RLEs of one (H, W) image into an (N, H, W) bool array.

    Compressed counts of that size go through :func:`decode_joined_counts` (all masks in one
    vectorised pass), others through the C decoder when available.
    """
    if not rles:
        return np.zeros((0, int(height), int(width)), bool)
    size = [int(height), int(width)]
    if all(isinstance(r.get("counts"), (str, bytes)) and [int(v) for v in r.get("size", ())] == size for r in rles):
        joined = b"\n".join(c.encode("ascii") if isinstance(c, str) else c for c in (r["counts"] for r in rles))
        return decode_joined_counts(np.frombuffer(joined, np.uint8), len(rles), int(height), int(width))
    if _fce_mask is not None and all(not isinstance(r.get("counts"), list) for r in rles):
        arr = _fce_mask.decode([{"size": [int(r["size"][0]), int(r["size"][1])], "counts": r["counts"]} for r in rles])
        return np.ascontiguousarray(np.moveaxis(np.asarray(arr, bool), 2, 0))
    return np.stack([rle_to_mask(r) for r in rles])


def decode_joined_counts(text: np.ndarray, n: int, height: int, width: int) -> np.ndarray:
    r"""Decode N compressed RLE counts strings of one (H, W) image, joined by ``"\n"``, in one pass.

    The inverse of pycocotools' ``rleToString`` vectorised over every character of every mask
    (5-bit groups with a continuation bit, counts delta-coded against the count two back from the
    fourth on), then one ``np.repeat`` of the runs and a per-mask OpenCV transpose from COCO's
    column-major order: several times faster than decoding mask by mask and copying.

    Args:
        text: (B,) uint8 ASCII of the strings joined by newlines (the detection cache's ``rle`` array).
        n: number of strings.
        height, width: the image size (px).

    Returns:
        (N, H, W) bool masks (C-contiguous).

    Raises:
        InputError: malformed text (a bad character, a truncated count, negative runs, runs that do
            not add up to H * W, or not N strings).
    """
    import cv2

    H, W = int(height), int(width)
    if n == 0:
        return np.zeros((0, H, W), bool)
    b = np.asarray(text, np.uint8).reshape(-1)
    sep = b == 10
    if int(sep.sum()) != n - 1:
        raise InputError(f"malformed RLE text: {int(sep.sum()) + 1} counts strings, expected {n}")
    string_of = np.cumsum(sep) - sep  # string index of each character
    ch = b[~sep].astype(np.int64) - 48
    m = string_of[~sep]
    if ch.size == 0 or ((ch < 0) | (ch > 63)).any():
        raise InputError("malformed RLE counts: empty, or a character outside '0'..'o'")
    end = (ch & 0x20) == 0  # last character of a count
    if not end[-1] or np.any(np.diff(m)[~end[:-1]] != 0):
        raise InputError("malformed RLE counts: a count is cut off at the end of a string")
    group = np.cumsum(end) - end
    n_counts = int(end.sum())
    first_char = np.flatnonzero(np.r_[True, end[:-1]])
    k = np.arange(ch.size) - first_char[group]  # position of the character in its count
    x = np.zeros(n_counts, np.int64)
    np.add.at(x, group, (ch & 0x1F) << (5 * k))
    nk = k[end] + 1
    neg = (ch[end] & 0x10) != 0  # sign bit of the last group: sign-extend
    x[neg] |= -(np.int64(1) << (5 * nk[neg]))
    gm = m[end]  # string (mask) of each count
    starts = np.flatnonzero(np.r_[True, gm[1:] != gm[:-1]])
    if starts.size != n:
        raise InputError("malformed RLE counts: an empty counts string")
    pos = np.arange(n_counts) - np.repeat(starts, np.diff(np.r_[starts, n_counts]))
    # c[i] = x[i] + c[i - 2] from the fourth count on: a running sum along each parity chain
    # (counts 1, 3, 5, ... and 2, 4, 6, ...), restarted in every mask
    c = x.copy()
    for parity in (0, 1):
        idx = np.flatnonzero((pos % 2 == parity) & (pos >= 1))
        if idx.size == 0:
            continue
        v = x[idx]
        cs = np.cumsum(v)
        g = gm[idx]
        f = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
        c[idx] = cs - np.repeat(cs[f] - v[f], np.diff(np.r_[f, idx.size]))
    total = np.bincount(gm, weights=c, minlength=n)
    if (c < 0).any() or not np.all(total == H * W):
        bad = int(np.flatnonzero(total != H * W)[0]) if not np.all(total == H * W) else int(gm[np.flatnonzero(c < 0)[0]])
        raise InputError(f"malformed RLE counts (mask {bad}): run lengths sum to {int(total[bad])}, expected {H}*{W}={H * W}")
    flat = np.repeat((pos % 2).astype(np.uint8), c)  # (N * W * H,): each mask column-major
    cols = flat.reshape(n, W, H)
    out = np.empty((n, H, W), np.uint8)
    for j in range(n):
        cv2.transpose(cols[j], dst=out[j])
    return out.view(bool)


def segmentation_to_mask(seg: Any, height: int, width: int) -> np.ndarray:
    """An annotation's ``segmentation`` (RLE dict, or polygon list ``[[x0, y0, x1, y1, ...], ...]``) as (H, W) bool.

    Raises:
        InputError: if it is neither.
    """
    if isinstance(seg, dict):
        return rle_to_mask(seg)
    if isinstance(seg, list):
        import cv2

        m = np.zeros((int(height), int(width)), np.uint8)
        polys = [np.asarray(p, np.float64).reshape(-1, 2) for p in seg if len(p) >= 6]
        if polys:
            cv2.fillPoly(m, [np.round(p).astype(np.int32) for p in polys], 1)
        return m.astype(bool)
    raise InputError(f"segmentation must be an RLE dict or a polygon list, got {type(seg).__name__}")
