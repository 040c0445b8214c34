"""COCO run-length encoding straight from a label image (all instances of a frame in one pass).

COCO RLE runs over the image in column-major (Fortran) order, alternating background and
foreground runs, starting with background. The compressed string form is pycocotools'
``rleToString``: counts delta-coded against the count two back (from the fourth on), written as
5-bit groups with a continuation bit, each offset by 48 (ASCII ``0``). The output is
byte-identical to pycocotools' and :mod:`lookaround_cli.io.coco`'s (which decodes them); this
module only adds a vectorised encoder that handles every instance of a frame at once.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np


def encode_counts(counts: np.ndarray) -> str:
    """Compress RLE counts into the COCO string form (identical to pycocotools).

    Args:
        counts: (M,) non-negative int run lengths (first one a background run, possibly 0).

    Returns:
        The ASCII counts string.
    """
    return encode_counts_many([counts])[0]


def encode_counts_many(counts: list[np.ndarray]) -> list[str]:
    """:func:`encode_counts` of several RLEs at once (one vectorised pass over all their runs).

    Args:
        counts: RLE run lengths, each (M_i,) with M_i >= 1.

    Returns:
        The ASCII counts strings, in order.
    """
    if not counts:
        return []
    lens = np.array([len(c) for c in counts], np.int64)
    c = np.concatenate([np.asarray(x, np.int64) for x in counts])
    start = np.concatenate([[0], np.cumsum(lens)[:-1]])
    # delta-code each count against the one two back in the same RLE, from the fourth on
    pos = np.arange(c.size) - np.repeat(start, lens)
    x = c.copy()
    d = np.flatnonzero(pos >= 3)
    x[d] -= c[d - 2]
    out = np.zeros((x.size, 14), np.uint8)
    n_chunks = np.zeros(x.size, np.int64)
    active = np.ones(x.size, bool)
    for j in range(14):  # 14 * 5 bits covers any int64 delta
        if not active.any():
            break
        ch = x & 0x1F
        x = x >> 5
        more = np.where(ch & 0x10, x != -1, x != 0)
        ch = np.where(more, ch | 0x20, ch) + 48
        out[:, j] = np.where(active, ch, 0)
        n_chunks += active
        active &= more
    keep = np.arange(out.shape[1])[None, :] < n_chunks[:, None]
    text = out[keep].tobytes().decode("ascii")
    ends = np.cumsum(np.add.reduceat(n_chunks, start)).tolist()
    return [text[i:j] for i, j in zip([0] + ends[:-1], ends)]


@functools.lru_cache(maxsize=16)
def _empty_counts(n: int) -> str:
    """Counts string of an all-background RLE of ``n`` pixels (cached: one per image size)."""
    return encode_counts(np.array([n]))


def _column_major(labels: np.ndarray) -> np.ndarray:
    """(H*W,) the label image in column-major order (OpenCV's transpose when it takes the dtype: several times faster)."""
    if labels.dtype in (np.int32, np.uint16, np.int16, np.uint8, np.int8) and labels.size:
        return cv2.transpose(np.ascontiguousarray(labels)).reshape(-1)
    return np.ascontiguousarray(labels.T).reshape(-1)


def encode_label_image(labels: np.ndarray, ids: np.ndarray) -> tuple[list[dict], np.ndarray, np.ndarray]:
    """COCO RLEs, tight boxes and areas of the pixels of each label id, from one pass over the image.

    Args:
        labels: (H, W) int label image.
        ids: (N,) label values to encode (each a separate mask).

    Returns:
        rles: N dicts ``{"size": [H, W], "counts": str}`` in the order of ``ids`` (an id that is
            not in the image gets an all-background RLE);
        boxes: (N, 4) float64 COCO boxes ``x, y, w, h`` (zeros for an absent id);
        areas: (N,) int64 pixel counts.
    """
    H, W = labels.shape
    flat = _column_major(labels)
    n = flat.size
    ids = np.asarray(ids).reshape(-1)
    boxes = np.zeros((ids.size, 4), np.float64)
    areas = np.zeros(ids.size, np.int64)
    empty = {"size": [H, W], "counts": _empty_counts(n)}
    if n == 0 or ids.size == 0:
        return [dict(empty) for _ in ids], boxes, areas
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [n]])
    vals = flat[starts]
    if vals.dtype == np.uint8:  # a table look-up, several times faster than np.isin
        wanted = np.zeros(256, bool)
        wanted[ids[(ids >= 0) & (ids < 256)].astype(np.intp)] = True
        sel = np.flatnonzero(wanted[vals])
    else:
        sel = np.flatnonzero(np.isin(vals, ids))
    sel = sel[np.argsort(vals[sel], kind="stable")]
    sv = vals[sel]
    sorted_ids = np.sort(ids)
    lo = np.searchsorted(sv, sorted_ids, side="left")
    hi = np.searchsorted(sv, sorted_ids, side="right")
    by_id = {int(i): (int(a), int(b)) for i, a, b in zip(sorted_ids, lo, hi)}
    all_counts: list[np.ndarray] = []
    present: list[int] = []
    for j, i in enumerate(ids.tolist()):
        a, b = by_id[int(i)]
        r = sel[a:b]
        if r.size == 0:
            continue
        s, e = starts[r], ends[r]
        counts = np.empty(2 * s.size + 1, np.int64)
        counts[0] = s[0]
        counts[2:-1:2] = s[1:] - e[:-1]
        counts[1::2] = e - s
        counts[-1] = n - e[-1]
        if counts[-1] == 0:
            counts = counts[:-1]
        all_counts.append(counts)
        present.append(j)
        c0, r0 = np.divmod(s, H)
        c1, r1 = np.divmod(e - 1, H)
        x0, x1 = int(c0.min()), int(c1.max())
        # A run that continues into the next column covers the bottom and the top rows.
        wraps = c1 > c0
        y0 = 0 if wraps.any() else int(r0.min())
        y1 = H - 1 if wraps.any() else int(r1.max())
        boxes[j] = (x0, y0, x1 - x0 + 1, y1 - y0 + 1)
        areas[j] = int((e - s).sum())
    out = [dict(empty) for _ in ids]
    for j, text in zip(present, encode_counts_many(all_counts)):
        out[j] = {"size": [H, W], "counts": text}
    return out, boxes, areas


def label_image_rles(labels: np.ndarray, ids: np.ndarray) -> list[dict]:
    """COCO compressed RLEs of the pixels of each label id (see :func:`encode_label_image`)."""
    return encode_label_image(labels, ids)[0]
