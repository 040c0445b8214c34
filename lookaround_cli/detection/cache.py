r"""The detection cache: a detector's outputs over a dataset, stored beside it.

Layout (``DATASET/detections/NAME/``)::

    meta.json          format, version, key, detector (architecture, class map, checkpoint hash and
                       path), settings, frame_count, chunk_size, feature_dim, complete, timing
    chunks/NNNNNN.npz  frames [NNNNNN, NNNNNN + chunk_size), written atomically, numpy only:
        frame_index (F,) int64        dataset frame indices of the chunk
        offsets     (F+1,) int64      detections of frame j are rows offsets[j]:offsets[j+1]
        boxes       (M, 4) float32    x0, y0, x1, y1 (px)
        scores      (M,) float32      class_probs[m, labels[m]]
        labels      (M,) int64        task labels 1..K
        class_probs (M, K+1) float32  background first, rows sum to 1
        features    (M, D) float16    box-head feature vectors
        rle         (B,) uint8        the masks' COCO compressed-RLE strings joined by "\n" (ASCII)
        size        (2,) int64        H, W of the masks

The cache key is a hash of the checkpoint's SHA-256, the model config, the class map and the
result-changing settings: rerunning with the same key does nothing; an interrupted run resumes at
the first missing chunk; a different key needs ``overwrite`` (or another name).
``meta.json`` says ``complete: true`` only once every chunk exists.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import shutil
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lookaround_cli import __version__
from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.detection.config import box_feature_dim
from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.atomic import write_bytes_atomic, write_json_atomic
from lookaround_cli.io.dataset import Dataset

FORMAT = "lookaround-detections"
VERSION = 1


def cache_dir(dataset: Dataset | Path | str, name: str) -> Path:
    """``DATASET/detections/NAME``."""
    root = dataset.root if isinstance(dataset, Dataset) else Path(dataset)
    if not name or "/" in name or name.startswith("."):
        raise InputError(f"detections name {name!r} must be a plain folder name")
    return root / "detections" / name


def cache_key(info: dict[str, Any], settings: dict[str, Any]) -> str:
    """16-hex-digit key of a detector identity + result-changing settings."""
    blob = json.dumps({"detector": info, "settings": settings}, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def _encode_chunk(frames: list[FrameDetections], indices: list[int]) -> bytes:
    import io

    dets = [d for d in frames]
    offsets = np.zeros(len(dets) + 1, np.int64)
    offsets[1:] = np.cumsum([len(d) for d in dets])
    k1 = dets[0].class_probs.shape[1]
    dim = next((d.features.shape[1] for d in dets if d.features is not None), 0)
    h, w = dets[0].image_size
    rles: list[str] = []
    for d in dets:
        rles.extend(r["counts"] for r in coco_io.masks_to_rles(d.masks))

    def cat(arrs: list[np.ndarray], shape: tuple[int, ...], dtype: Any) -> np.ndarray:
        return np.concatenate(arrs).astype(dtype) if arrs else np.zeros(shape, dtype)

    arrays: dict[str, Any] = dict(
        frame_index=np.asarray(indices, np.int64), offsets=offsets,
        boxes=cat([d.boxes if d.boxes is not None else np.zeros((len(d), 4)) for d in dets], (0, 4), np.float32),
        scores=cat([d.scores for d in dets], (0,), np.float32),
        labels=cat([d.labels for d in dets], (0,), np.int64),
        class_probs=cat([d.class_probs for d in dets], (0, k1), np.float32),
        features=cat([d.features if d.features is not None else np.zeros((len(d), dim)) for d in dets], (0, dim), np.float16),
        rle=np.frombuffer("\n".join(rles).encode("ascii"), np.uint8),
        size=np.array([h, w], np.int64),
    )
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _decode_chunk(path: Path) -> list[FrameDetections]:
    with np.load(path, allow_pickle=False) as z:
        a = {k: z[k] for k in z.files}
    h, w = (int(x) for x in a["size"])
    off = a["offsets"]
    n_total = int(off[-1])
    n_counts = int(np.count_nonzero(a["rle"] == 10)) + 1 if a["rle"].size else 0
    if n_counts != n_total:
        raise InputError(f"{path}: {n_counts} masks for {n_total} detections: damaged chunk; rerun detect with `overwrite=True`")
    try:
        masks_all = coco_io.decode_joined_counts(a["rle"], n_total, h, w)
    except InputError as err:
        raise InputError(f"{path}: {err}: damaged chunk; rerun detect with `overwrite=True`") from None
    feats = a["features"].astype(np.float32)
    out = []
    for j in range(len(a["frame_index"])):
        s, e = int(off[j]), int(off[j + 1])
        out.append(FrameDetections(masks=masks_all[s:e], class_probs=a["class_probs"][s:e], scores=a["scores"][s:e],
                                   labels=a["labels"][s:e], boxes=a["boxes"][s:e],
                                   features=feats[s:e] if feats.shape[1] else None))
    return out


@dataclass
class DetectionCache:
    """Read access to ``DATASET/detections/NAME`` (open it with :meth:`open`).

    Attributes:
        root: the cache folder.
        meta: its ``meta.json``.
        frames_run: frames the detector ran on in the call that returned this object (0: all cached).
        frames_resumed: frames an interrupted earlier run had already done, reused by this call.
    """

    root: Path
    meta: dict[str, Any]
    frames_run: int = 0
    frames_resumed: int = 0

    @staticmethod
    def open(dataset: Dataset | Path | str, name: str, allow_incomplete: bool = False) -> "DetectionCache":
        """Open the detections ``name`` of a dataset.

        Raises:
            InputError: no such cache, or an incomplete one (unless ``allow_incomplete``).
        """
        root = cache_dir(dataset, name)
        meta_path = root / "meta.json"
        if not meta_path.is_file():
            ds_root = dataset.root if isinstance(dataset, Dataset) else Path(dataset)
            have = sorted(p.parent.name for p in (ds_root / "detections").glob("*/meta.json"))
            raise InputError(f"{root}: no detections named {name!r} (run `lookaround detect {ds_root} --detector {name} --weights ...`"
                             f"{'; have: ' + ', '.join(have) if have else ''})")
        meta = json.loads(meta_path.read_text())
        if meta.get("format") != FORMAT:
            raise InputError(f"{meta_path}: not a detections cache")
        if not meta.get("complete") and not allow_incomplete:
            raise InputError(f"{root}: detections are incomplete (interrupted run); rerun `lookaround detect` to finish them")
        return DetectionCache(root, meta)

    def __len__(self) -> int:
        return int(self.meta["frame_count"])

    @property
    def chunk_size(self) -> int:
        return int(self.meta["chunk_size"])

    @property
    def class_names(self) -> list[str]:
        return list(self.meta["class_names"])

    def chunk_path(self, start: int) -> Path:
        return self.root / "chunks" / f"{start:06d}.npz"

    def load_chunk(self, start: int) -> list[FrameDetections]:
        p = self.chunk_path(start)
        if not p.is_file():
            raise InputError(f"{p}: missing chunk; rerun `lookaround detect` to finish the cache")
        return _decode_chunk(p)

    def __getitem__(self, index: int) -> FrameDetections:
        """Detections of dataset frame ``index``."""
        n = len(self)
        if index < 0:
            index += n
        if not 0 <= index < n:
            raise IndexError(index)
        start = index - index % self.chunk_size
        if getattr(self, "_cached_start", None) != start:
            self._cached = self.load_chunk(start)
            self._cached_start = start
        return self._cached[index - start]

    def __iter__(self) -> Iterator[FrameDetections]:
        for start in range(0, len(self), self.chunk_size):
            yield from self.load_chunk(start)

    def iter_boxes(self) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        """``(frame_index, boxes (N, 4) xyxy, scores (N,), labels (N,))`` per frame, without decoding masks."""
        for start in range(0, len(self), self.chunk_size):
            p = self.chunk_path(start)
            if not p.is_file():
                raise InputError(f"{p}: missing chunk; rerun `lookaround detect` to finish the cache")
            with np.load(p, allow_pickle=False) as z:
                fi, off, boxes, scores, labels = z["frame_index"], z["offsets"], z["boxes"], z["scores"], z["labels"]
            for j in range(len(fi)):
                s, e = int(off[j]), int(off[j + 1])
                yield int(fi[j]), boxes[s:e], scores[s:e], labels[s:e]


def load_detections(dataset: Dataset | Path | str, name: str) -> list[FrameDetections]:
    """All cached detections of ``name``, one :class:`FrameDetections` per dataset frame, in order.

    Masks are decoded to (N, H, W) bool arrays; for long datasets prefer iterating
    :class:`DetectionCache` (one chunk in memory at a time).
    """
    return list(DetectionCache.open(dataset, name))


def dataset_fingerprint(dataset: Dataset) -> str:
    """Hash of ``frames.jsonl`` and the dataset's creation stamp (a re-ingested dataset gets a new key)."""
    h = hashlib.sha256((dataset.root / "frames.jsonl").read_bytes())
    h.update(str(dataset.meta.get("created_at", "")).encode())
    return h.hexdigest()[:16]


def run_detection(dataset: Dataset, name: str, detector: Any, overwrite: bool = False,
                  progress: Callable[[int, int], None] | None = None) -> DetectionCache:
    """Run ``detector`` over every frame of ``dataset`` into ``DATASET/detections/NAME``.

    Args:
        dataset: the dataset.
        name: cache name.
        detector: a :class:`lookaround_cli.detection.inference.Detector`.
        overwrite: delete an existing cache of that name first (and recompute everything).
        progress: ``update(done_frames, total_frames)`` callback.

    Returns:
        The complete cache.

    Raises:
        OutputExistsError: a cache of that name exists with another key and ``overwrite`` is false.

    A cache with the same key is reused: complete, it returns at once; interrupted, the missing
    chunks are computed.
    """
    root = cache_dir(dataset, name)
    info = detector.info.to_dict()
    settings = {**detector.config.result_settings(), "precision": "bf16" if detector.bf16 else "fp32",
                "dataset": dataset_fingerprint(dataset)}
    key = cache_key(info, settings)
    n = len(dataset)
    chunk = int(detector.config.chunk_size)
    meta_path = root / "meta.json"
    if root.exists() and overwrite:
        if not meta_path.is_file() and any(root.iterdir()):
            raise OutputExistsError(f"{root}: holds files that are not lookaround detections (no meta.json); "
                                    "refusing to replace it: choose another `name`")
        shutil.rmtree(root)
    elif meta_path.is_file():
        old = json.loads(meta_path.read_text())
        if old.get("key") != key or int(old.get("frame_count", -1)) != n or int(old.get("chunk_size", -1)) != chunk:
            raise OutputExistsError(f"{root}: detections {name!r} were made with other weights or settings; "
                                    "pass `overwrite=True` to replace them or choose another `name`")
        if old.get("complete"):
            if progress:
                progress(n, n)
            return DetectionCache(root, old, 0)
    (root / "chunks").mkdir(parents=True, exist_ok=True)
    meta: dict[str, Any] = {
        "format": FORMAT, "version": VERSION, "key": key, "name": name,
        "detector": {k: info[k] for k in ("source", "sha256")}, "model_config": info["model_config"],
        "class_map": info["class_map"], "class_names": list(detector.info.class_map.task_names),
        "settings": settings, "frame_count": n, "chunk_size": chunk, "complete": False,
        "created_by": f"lookaround {__version__}",
        "created_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    write_json_atomic(meta_path, meta)
    cache = DetectionCache(root, meta)
    todo = [s for s in range(0, n, chunk) if not cache.chunk_path(s).is_file()]
    done = n - sum(min(chunk, n - s) for s in todo)
    resumed = done
    if progress:
        progress(done, n)
    t0 = time.perf_counter()
    frames_run = 0
    with ThreadPoolExecutor(max_workers=2) as pool:
        def load(start: int) -> list[np.ndarray]:
            return [dataset.load_rgb(i) for i in range(start, min(start + chunk, n))]

        pending = pool.submit(load, todo[0]) if todo else None
        for j, start in enumerate(todo):
            assert pending is not None
            images = pending.result()
            pending = pool.submit(load, todo[j + 1]) if j + 1 < len(todo) else None
            dets: list[FrameDetections] = []
            bs = max(1, int(detector.config.batch_size))
            for b in range(0, len(images), bs):
                dets.extend(detector(images[b:b + bs]))
                if progress:
                    progress(done + len(dets), n)
            write_bytes_atomic(cache.chunk_path(start), _encode_chunk(dets, list(range(start, start + len(images)))))
            done += len(images)
            frames_run += len(images)
    elapsed = time.perf_counter() - t0
    meta["complete"] = True
    meta["feature_dim"] = box_feature_dim(detector.info.model_config)
    meta["timing"] = {"frames_run": frames_run, "seconds": round(elapsed, 3),
                      "frames_per_s": round(frames_run / elapsed, 3) if elapsed > 0 and frames_run else None,
                      "device": str(detector.device)}
    write_json_atomic(meta_path, meta)
    return DetectionCache(root, meta, frames_run, resumed)


def write_cache(dataset: Dataset, name: str, meta: dict[str, Any], frames: Callable[[int], FrameDetections],
                chunk_size: int = 64, overwrite: bool = False,
                progress: Callable[[int, int], None] | None = None) -> DetectionCache:
    """Write detections computed elsewhere (e.g. imported from a file) as the cache ``DATASET/detections/NAME``.

    Args:
        dataset: the dataset.
        name: cache name.
        meta: identity of the detections: ``key`` (same key = same content: an existing complete
            cache with it is returned as is), ``detector``, ``class_names`` and any extra fields.
        frames: ``frames(i)`` gives the detections of dataset frame ``i``.
        chunk_size: frames per chunk file.
        overwrite: replace a cache of that name with another key.
        progress: ``update(done_frames, total_frames)``.

    Raises:
        OutputExistsError: a cache of that name exists with another key and ``overwrite`` is false.
    """
    root = cache_dir(dataset, name)
    meta_path = root / "meta.json"
    n = len(dataset)
    if meta_path.is_file() and not overwrite:
        old = json.loads(meta_path.read_text())
        if old.get("key") == meta["key"] and old.get("complete") and int(old.get("frame_count", -1)) == n:
            if progress:
                progress(n, n)
            return DetectionCache(root, old, 0)
        raise OutputExistsError(f"{root}: detections {name!r} exist and were made from other inputs; "
                                "pass `overwrite=True` to replace them or choose another `name`")
    if root.exists():
        shutil.rmtree(root)
    (root / "chunks").mkdir(parents=True, exist_ok=True)
    full: dict[str, Any] = {"format": FORMAT, "version": VERSION, "name": name, **meta, "frame_count": n,
                            "chunk_size": int(chunk_size), "feature_dim": int(meta.get("feature_dim", 0)), "complete": False,
                            "created_by": f"lookaround {__version__}",
                            "created_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
    write_json_atomic(meta_path, full)
    cache = DetectionCache(root, full)
    for start in range(0, n, chunk_size):
        idx = list(range(start, min(start + chunk_size, n)))
        dets = [frames(i) for i in idx]
        write_bytes_atomic(cache.chunk_path(start), _encode_chunk(dets, idx))
        if progress:
            progress(idx[-1] + 1, n)
    full["complete"] = True
    write_json_atomic(meta_path, full)
    return DetectionCache(root, full, n)
