"""Benchmark: semantic voxel map update, frames/s at 320x240 and 640x480.

Input: the first frames of ``../shared/data/open3d_livingroom`` (real depth and poses) with
geometric "detections" (depth-discontinuity segments, each a detection with a seeded random
class-probability vector over K = 6 classes); without that folder, a synthetic box scene. Masks
are prepared before timing: detector time is excluded, as in the issue.

Compared with two straightforward implementations of the same update (the reference code's
approach), which share our vectorised pixel selection and back-projection and differ only in the
voxel accumulation:

- ``python-dict``: a Python loop over points, a dict from voxel index to per-voxel arrays;
- ``kdtree``: a scipy cKDTree over the existing voxel centres, rebuilt every frame, matches the
  frame's voxels; the accumulation is again a Python loop over points.

Run: ``.venv/bin/python -m benchmarks.bench_voxel_map [--frames 60] [--baseline-frames 4]``
Writes ``benchmarks/results/voxel_map.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from benchmarks.common import ROOT, K, DictMap, downsample, load_frames

from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.mapping.config import MapConfig
from lookaround_cli.mapping.noise import depth_segments
from lookaround_cli.mapping.voxel_map import SemanticVoxelMap, mask_points, world_points

def _segment_detections(depth: np.ndarray, rng: np.random.Generator) -> FrameDetections:
    seg = depth_segments(depth, min_area=depth.size // 600, max_segments=20)
    ids = np.arange(1, seg.max() + 1)
    masks = seg[None] == ids[:, None, None]
    probs = rng.dirichlet(np.ones(K + 1), size=ids.size).astype(np.float32)
    probs /= probs.sum(axis=1, keepdims=True)
    labels = probs[:, 1:].argmax(axis=1) + 1
    return FrameDetections(masks, probs, probs[np.arange(ids.size), labels], labels)


class KDTreeMap(DictMap):
    """Per-frame KD-tree over existing voxel centres to match points to voxels, then a point loop."""

    def __init__(self, config: MapConfig) -> None:
        super().__init__(config)
        self.centres = np.zeros((0, 3))
        self.entries: list[list] = []

    def add_frame(self, depth, intr, T, dets) -> None:
        vs = self.config.voxel_size
        pix, det, z = mask_points(depth, intr, dets, self.config)
        pts = world_points(pix, z, intr, T)
        centres = (np.floor(pts / vs) + 0.5) * vs
        if len(self.centres):
            dist, idx = cKDTree(self.centres).query(centres, distance_upper_bound=vs / 2)
        else:
            idx = np.full(len(pts), len(self.centres))
        seen = set()
        new_index: dict[tuple, int] = {}
        new_centres = []
        for c, i, n in zip(centres.tolist(), idx.tolist(), det.tolist()):
            if i >= len(self.centres):
                t = tuple(c)
                i = new_index.get(t)
                if i is None:
                    i = len(self.centres) + len(new_centres)
                    new_index[t] = i
                    new_centres.append(c)
                    self.entries.append([np.zeros(K + 1), 0, np.zeros(K + 1, np.float32)])
            if (i, n) in seen:
                continue
            seen.add((i, n))
            e = self.entries[i]
            e[0] += dets.class_probs[n]
            e[1] += 1
            np.maximum(e[2], dets.class_probs[n], out=e[2])
        if new_centres:
            self.centres = np.concatenate([self.centres, np.array(new_centres)])


def time_ours(frames, repeats: int = 3) -> dict:
    best_inc = best_batch = np.inf
    for _ in range(repeats):
        vmap = SemanticVoxelMap(K)
        t0 = time.perf_counter()
        for fr in frames:
            vmap.add_frame(*fr)
        vmap.voxels()
        best_inc = min(best_inc, time.perf_counter() - t0)
        t0 = time.perf_counter()
        batch = SemanticVoxelMap.build(frames, K)
        batch.voxels()
        best_batch = min(best_batch, time.perf_counter() - t0)
    return {"incremental_fps": len(frames) / best_inc, "batch_fps": len(frames) / best_batch,
            "voxels": len(vmap), "ms_per_frame": 1000 * best_inc / len(frames)}, vmap


def time_baseline(cls, frames) -> tuple[float, object]:
    m = cls(MapConfig())
    t0 = time.perf_counter()
    for fr in frames:
        m.add_frame(*fr)
    return len(frames) / (time.perf_counter() - t0), m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--baseline-frames", type=int, default=4)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "voxel_map.json")
    args = ap.parse_args()
    source, raw = load_frames(args.frames)
    rng = np.random.default_rng(0)
    results = {"source": source, "frames": len(raw), "K": K, "config": MapConfig().to_dict(),
               "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
                           "processor": platform.processor() or platform.machine()},
               "resolutions": {}}
    for name in ("320x240", "640x480"):
        frames = []
        for depth, intr, T in raw:
            if name == "320x240":
                depth, intr = downsample(depth, intr)
            frames.append((depth, intr, T, _segment_detections(depth, rng)))
        cfg = MapConfig()
        points = np.mean([mask_points(d, i, dt, cfg)[0].size for d, i, _, dt in frames])
        ours, vmap = time_ours(frames)
        bl = frames[: args.baseline_frames]
        dict_fps, dict_map = time_baseline(DictMap, bl)
        kd_fps, _ = time_baseline(KDTreeMap, bl)
        # Same result: the baseline's voxels match ours on the same frames, up to points lying
        # exactly on a voxel face (float32 vs float64 tie-breaking; the livingroom's frame 0 has
        # the identity pose and millimetre depth, so thousands of its points sit on z = k * 5 cm).
        check = SemanticVoxelMap.build(bl, K).voxels()
        ours_keys = {tuple(x) for x in check.ijk.tolist()}
        agree = len(ours_keys & set(dict_map.vox)) / max(len(ours_keys | set(dict_map.vox)), 1)
        r = {**ours, "points_per_frame": float(points),
             "detections_per_frame": float(np.mean([len(f[3]) for f in frames])),
             "mask_coverage": float(np.mean([f[3].masks.any(axis=0).mean() for f in frames])),
             "baseline_python_dict_fps": dict_fps, "baseline_kdtree_fps": kd_fps,
             "speedup_vs_python_dict": ours["incremental_fps"] / dict_fps,
             "speedup_vs_kdtree": ours["incremental_fps"] / kd_fps,
             "baseline_voxel_jaccard": agree, "baseline_frames": len(bl)}
        results["resolutions"][name] = r
        print(f"{name}: ours {r['incremental_fps']:.1f} frames/s incremental ({r['ms_per_frame']:.1f} ms), "
              f"{r['batch_fps']:.1f} batch; python-dict {dict_fps:.2f} (x{r['speedup_vs_python_dict']:.0f}), "
              f"kdtree {kd_fps:.2f} (x{r['speedup_vs_kdtree']:.0f}); {points:.0f} points/frame, "
              f"{r['detections_per_frame']:.1f} dets/frame, voxel agreement {agree:.4f}")
    # Many small detections (per-mask overhead): 20 random 100x100 px masks per frame.
    many = []
    for depth, intr, T in raw:
        masks = np.zeros((20, intr.height, intr.width), bool)
        for n in range(20):
            y, x = rng.integers(0, intr.height - 100), rng.integers(0, intr.width - 100)
            masks[n, y:y + 100, x:x + 100] = True
        probs = rng.dirichlet(np.ones(K + 1), size=20).astype(np.float32)
        probs /= probs.sum(axis=1, keepdims=True)
        labels = probs[:, 1:].argmax(axis=1) + 1
        many.append((depth, intr, T, FrameDetections(masks, probs, probs[np.arange(20), labels], labels)))
    ours, _ = time_ours(many)
    results["resolutions"]["640x480_20_box_masks"] = {
        **ours, "detections_per_frame": 20.0,
        "mask_coverage": float(np.mean([f[3].masks.any(axis=0).mean() for f in many]))}
    print(f"640x480, 20 box masks/frame: ours {ours['incremental_fps']:.1f} frames/s incremental")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
