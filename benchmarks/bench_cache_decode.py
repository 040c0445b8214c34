"""Benchmark: decoding the detection cache's masks, and the label step on a real recording.

Input: the Open3D / ICL-NUIM living room (``../shared/data/open3d_livingroom``, every 7th frame,
31 frames at 640x480) with the sample detector's shipped detections
(``data_samples/detections/livingroom_compact_source.json``, 567 masks), ingested and imported
into a scratch dataset exactly as in ``docs/your-detector.md``.

Timed (process CPU time, best of ``--repeats``):

- ``decode``: every cache chunk's masks to (N, H, W) bool. New: ``coco.decode_joined_counts``
  (one vectorised pass over the chunk's joined counts text, one ``np.repeat``, an OpenCV transpose
  per mask). Baseline in the same run: the previous path, faster_coco_eval's C decoder mask by
  mask (``mask.decode``), then a bool copy and a C-contiguous copy of the (H, W, N) result.
  Both outputs are compared element by element;
- ``label``: ``run_label`` on that dataset (reconciliation, no artefacts), with the share of its
  time spent reading detections.

Run: ``.venv/bin/python -m benchmarks.bench_cache_decode [--repeats 3]``
Writes ``benchmarks/results/cache_decode.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from benchmarks.common import DATA, ROOT, WORK

from lookaround_cli.detection.cache import DetectionCache
from lookaround_cli.io import coco as coco_io
from lookaround_cli.labeling import LabelConfig, run_label

DETS = ROOT / "data_samples" / "detections" / "livingroom_compact_source.json"
CLASSES = "couch,potted plant,bed,toilet,tv,dining table"


def previous_decode(text: np.ndarray, h: int, w: int) -> np.ndarray:
    """The previous ``rles_to_masks`` path: the C decoder, then a bool and a contiguous copy."""
    from faster_coco_eval.core import mask as fce_mask

    counts = text.tobytes().decode("ascii").split("\n")
    arr = fce_mask.decode([{"size": [h, w], "counts": c} for c in counts])
    return np.ascontiguousarray(np.moveaxis(np.asarray(arr, bool), 2, 0))


def cpu_best(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        c = time.process_time()
        fn()
        best = min(best, time.process_time() - c)
    return best


def label_cpu(ds: Path, out: Path, cfg: LabelConfig, repeats: int) -> tuple[float, dict]:
    """Best process CPU time (s) of ``run_label`` and that run's timing breakdown (wall s)."""
    best, timing = np.inf, {}
    for _ in range(repeats):
        c = time.process_time()
        res = run_label(ds, "cs", out, cfg, overwrite=True)
        if time.process_time() - c < best:
            best, timing = time.process_time() - c, dict(res.summary.timing)
    return best, timing


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "cache_decode.json")
    args = ap.parse_args()
    if not DATA.is_dir():
        sys.exit(f"{DATA} not found: this benchmark needs the third-party living-room recording")
    cv2.setNumThreads(1)
    work = WORK / "cache_decode"
    shutil.rmtree(work, ignore_errors=True)
    ds = work / "livingroom"
    cli = [sys.executable, "-m", "lookaround_cli"]
    subprocess.run(cli + ["ingest", str(DATA), "--out", str(ds), "--stride", "7"], check=True, capture_output=True)
    subprocess.run(cli + ["detect", str(ds), "--import", str(DETS), "--detector", "cs", "--classes", CLASSES],
                   check=True, capture_output=True)
    cache = DetectionCache.open(ds, "cs")
    chunks = []
    for start in range(0, len(cache), cache.chunk_size):
        with np.load(cache.chunk_path(start)) as z:
            chunks.append((z["rle"].copy(), int(z["offsets"][-1]), *(int(x) for x in z["size"])))
    masks = sum(n for _, n, _, _ in chunks)
    h, w = chunks[0][2], chunks[0][3]
    same = all(np.array_equal(coco_io.decode_joined_counts(t, n, hh, ww), previous_decode(t, hh, ww))
               for t, n, hh, ww in chunks)
    t_new = cpu_best(lambda: [coco_io.decode_joined_counts(t, n, hh, ww) for t, n, hh, ww in chunks], args.repeats)
    t_old = cpu_best(lambda: [previous_decode(t, hh, ww) for t, _, hh, ww in chunks], args.repeats)
    cfg = LabelConfig(artefacts=False)
    out = work / "labels.json"
    run_label(ds, "cs", out, cfg, overwrite=True)
    t_label, timing = label_cpu(ds, out, cfg, args.repeats)
    # the same step with the previous decoder, in the same run
    new_decoder = coco_io.decode_joined_counts
    coco_io.decode_joined_counts = lambda t, n, hh, ww: previous_decode(t, hh, ww)  # type: ignore[assignment]
    try:
        t_label_prev, timing_prev = label_cpu(ds, out, cfg, args.repeats)
    finally:
        coco_io.decode_joined_counts = new_decoder
    frames = len(cache)
    r = {"source": "open3d_livingroom, every 7th frame, sample detector's shipped detections", "frames": frames,
         "masks": masks, "size": [h, w], "opencv_threads": 1,
         "decode_previous_ms_per_mask": 1000 * t_old / masks, "decode_ms_per_mask": 1000 * t_new / masks,
         "decode_speedup": t_old / t_new, "decode_identical": bool(same),
         "label_step_cpu_s": t_label, "label_step_cpu_fps": frames / t_label,
         "label_step_detections_wall_s": timing.get("detections_s"), "label_step_total_wall_s": timing.get("total_s"),
         "label_step_breakdown_s": timing, "label_step_previous_decoder_cpu_s": t_label_prev,
         "label_step_previous_decoder_cpu_fps": frames / t_label_prev,
         "label_step_previous_decoder_detections_wall_s": timing_prev.get("detections_s"),
         "label_step_speedup": t_label_prev / t_label, "load_average_1min": os.getloadavg()[0],
         "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__}}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(r, indent=2) + "\n")
    md = [f"# Detection-cache decode ({r['source']})", "", "Command: `.venv/bin/python -m benchmarks.bench_cache_decode`", "",
          f"{frames} frames, {masks} masks of {h}x{w}; process CPU time, best of {args.repeats}; OpenCV 1 thread; "
          f"load average {r['load_average_1min']:.1f} (shared machine).", "",
          "| | ms per mask | |", "|---|---|---|",
          f"| previous: C decoder mask by mask + bool copy + contiguous copy | {r['decode_previous_ms_per_mask']:.3f} | baseline |",
          f"| `decode_joined_counts` (one vectorised pass per chunk) | {r['decode_ms_per_mask']:.3f} | "
          f"x{r['decode_speedup']:.1f}, masks identical: {'yes' if same else 'NO'} |", "",
          "Label step on this dataset (`run_label`, reconciliation, no artefacts), both decoders in this run:", "",
          "| | CPU s | frames/CPU-s | reading detections (wall s) |", "|---|---|---|---|",
          f"| previous decoder | {t_label_prev:.2f} | {frames / t_label_prev:.1f} | {timing_prev.get('detections_s', 0):.2f} |",
          f"| `decode_joined_counts` | {t_label:.2f} | {frames / t_label:.1f} | {timing.get('detections_s', 0):.2f} |", "",
          f"The step is x{t_label_prev / t_label:.2f} faster on this real recording.", "",
          "What is left: the full-frame masks themselves. Each mask's 307,200 bytes are written by the `np.repeat` "
          "of its runs and again by the transpose from COCO's column-major order (about 1.5 GB/s together on this "
          "machine). Going further means not materialising full-frame masks (masks cropped to their boxes in "
          "`FrameDetections`), a change of the mapping code's interface, not of the decoder.", ""]
    args.out.with_suffix(".md").write_text("\n".join(md))
    shutil.rmtree(work, ignore_errors=True)
    print("\n".join(md))


if __name__ == "__main__":
    main()
