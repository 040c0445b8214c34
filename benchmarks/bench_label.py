"""Benchmark: the ``label`` step per frame (map update + pseudo-label projection), 320x240 and 640x480.

Input: the first frames of ``../shared/data/open3d_livingroom`` (real depth and poses; without
it, a synthetic box scene) with geometric "detections": depth-discontinuity segments, each one a
detection whose class is a function of where the segment lies in the world (so a surface keeps
its class across views) and whose probability vector is seeded noise around it. Detections are
prepared before timing (detector time excluded, as in the issue).

Timed, best of ``--repeats``:

- ``map``: :meth:`SemanticVoxelMap.add_frame` (the target: >= 50 frames/s at 640x480), and the
  co-detection sampling that the instance merge needs;
- ``instances``: components, co-detection merge, render preparation (once per map);
- ``project``: :func:`project_frame` + COCO annotations (RLE) for every frame;
- ``label step``: :func:`run_label` on a dataset of those frames with an in-memory detection
  source: depth decoding (once; decoded depth is cached between the passes), map, instances, the
  view-support pass, projection, annotations and the COCO file written (target: >= 50 frames/s at
  640x480); once without and once with the artefacts (target: artefacts at most halve the rate).

Targets (issue 24): the whole step >= 50 frames/s at 640x480, the projection >= 20x the KD-tree
baseline at a pixel agreement >= 0.99, artefacts no more than halving the rate. Every ratio is
taken within one run (the machine is shared); frames/s from process CPU time are reported beside
wall-clock ones.

Baseline, the reference code's approach on the same input: a per-point Python dict for the map
(``DictMap`` of ``bench_voxel_map.py``), and for the projection a KD-tree over the instances'
voxel centres queried with every back-projected pixel (nearest voxel within one voxel size
gives the pixel's instance), then one mask, box and RLE per instance.

Run: ``.venv/bin/python -m benchmarks.bench_label [--frames 60] [--baseline-frames 4] [--cv-threads 1]``
(OpenCV runs on ``--cv-threads`` threads; the step is also timed once with OpenCV's default pool.)
Writes ``benchmarks/results/label.json`` and ``benchmarks/results/label.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import time
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial import cKDTree

from benchmarks.common import ROOT, DictMap, downsample, load_frames

from lookaround_cli.config_override import override
from lookaround_cli.core.detections import FrameDetections, boxes_from_masks
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.dataset import DatasetWriter
from lookaround_cli.labeling import LabelConfig, RenderSet, project_frame, run_label
from lookaround_cli.labeling.annotate import projection_annotations
from lookaround_cli.labeling.consolidate import CoDetections, codetection_groups, merge_instances
from lookaround_cli.mapping.config import MapConfig
from lookaround_cli.mapping.instances import extract_instances
from lookaround_cli.mapping.noise import depth_segments
from lookaround_cli.mapping.voxel_map import SemanticVoxelMap

K = 6
CLASSES = ("couch", "potted plant", "bed", "toilet", "tv", "dining table")
WORK = ROOT / "benchmarks" / "_work" / "label"


def world_class_detections(depth: np.ndarray, intr: Intrinsics, T: np.ndarray, rng: np.random.Generator) -> FrameDetections:
    """Depth segments as detections, the class a function of the segment's world position (1 m cells)."""
    seg = depth_segments(depth, min_area=depth.size // 600, max_segments=20)
    ids = np.arange(1, seg.max() + 1)
    masks = seg[None] == ids[:, None, None]
    labels = np.zeros(ids.size, np.int64)
    for n, m in enumerate(masks):
        v, u = np.nonzero(m)
        z = depth[v, u]
        p = np.median(np.stack([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z], 1), axis=0)
        w = T[:3, :3] @ p + T[:3, 3]
        c = np.floor(w / 1.0).astype(np.int64)
        labels[n] = int((c[0] * 73856093 ^ c[1] * 19349663 ^ c[2] * 83492791) % K) + 1
    probs = rng.dirichlet(np.ones(K + 1), size=ids.size) * 0.4
    probs[np.arange(ids.size), labels] += rng.uniform(0.4, 0.6, size=ids.size)
    probs = (probs / probs.sum(axis=1, keepdims=True)).astype(np.float32)
    labels = probs[:, 1:].argmax(axis=1) + 1
    return FrameDetections(masks, probs, probs[np.arange(ids.size), labels], labels, boxes_from_masks(masks))


def kdtree_projection(tree: cKDTree, voxel_inst: np.ndarray, depth: np.ndarray, intr: Intrinsics, T: np.ndarray,
                      voxel_size: float, min_area: float) -> list[dict]:
    """Baseline projection: nearest instance voxel of every back-projected pixel, then per-instance masks."""
    v, u = np.nonzero(depth > 0)
    z = depth[v, u].astype(np.float64)
    pts = np.stack([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z], 1) @ T[:3, :3].T + T[:3, 3]
    dist, idx = tree.query(pts, distance_upper_bound=voxel_size)
    lab = np.full(depth.shape, -1, np.int64)
    hit = np.isfinite(dist)
    lab[v[hit], u[hit]] = voxel_inst[idx[hit]]
    out = []
    for i in np.unique(lab[lab >= 0]).tolist():
        m = lab == i
        if m.sum() < min_area:
            continue
        out.append({"instance": i, "segmentation": coco_io.mask_to_rle(m), "bbox": coco_io.bbox_from_mask(m),
                    "area": float(m.sum())})
    return out


class MemorySource:
    """In-memory detections (detector time excluded)."""

    name = "benchmark-segments"
    class_names = CLASSES

    def __init__(self, dets: list[FrameDetections]) -> None:
        self.dets = dets

    def get(self, index: int, depth=None) -> FrameDetections:
        return self.dets[index]

    def describe(self) -> dict:
        return {"name": self.name}


CPU_TIMES: dict[str, float] = {}
#: OpenCV's own thread count before ``--cv-threads`` changes it.
CV_DEFAULT_THREADS = cv2.getNumThreads()


def best_of(fn, repeats: int, name: str | None = None) -> float:
    """Best wall time (s) of ``repeats`` runs; the best process CPU time goes to ``CPU_TIMES[name]``
    (on a shared machine the CPU time is the steadier number: it does not count waiting for a core)."""
    best = cpu = np.inf
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    if name:
        CPU_TIMES[name] = cpu
    return best


def bench_resolution(name: str, frames: list, args) -> dict:
    n = len(frames)
    cfg = LabelConfig(artefacts=False, classes=CLASSES)
    mcfg = MapConfig()
    state: dict = {}

    def do_map() -> None:
        vmap = SemanticVoxelMap(K, mcfg)
        for d, intr, T, dets in frames:
            vmap.add_frame(d, intr, T, dets)
        vmap.voxels()
        state["vmap"] = vmap

    def do_codet() -> None:
        cd = CoDetections(mcfg)
        for d, intr, T, dets in frames:
            cd.add_frame(d, intr, T, dets)
        state["codet"] = cd

    def do_instances() -> None:
        inst = extract_instances(state["vmap"])
        g = codetection_groups(inst, *state["codet"].arrays())
        inst = merge_instances(state["vmap"], inst, g.groups)
        state["inst"], state["rs"] = inst, RenderSet.from_instances(inst)

    def do_project() -> None:
        inst, rs = state["inst"], state["rs"]
        ids = np.arange(len(inst)) + 1
        labels = 0
        for k, (d, intr, T, _) in enumerate(frames):
            p = project_frame(rs, d, intr, T, min_area=cfg.min_area_px(intr.height, intr.width))
            labels += len(projection_annotations(p, inst.classes, inst.mean_probs, ids, k + 1, 1, True))
        state["labels"] = labels

    t_map = best_of(do_map, args.repeats, "map")
    t_codet = best_of(do_codet, args.repeats, "codet")
    t_inst = best_of(do_instances, args.repeats, "inst")
    t_proj = best_of(do_project, args.repeats, "proj")
    # The whole step through run_label, on a dataset of these frames.
    root = WORK / name
    if root.exists():
        shutil.rmtree(root)
    with DatasetWriter(root, rgb_format="jpg") as w:
        intr0 = frames[0][1]
        cam = w.add_camera("cam", intr0)
        for k, (d, _intr, T, _) in enumerate(frames):
            gray = np.clip(d * 40, 0, 255).astype(np.uint8)
            w.add_frame(rgb=np.repeat(gray[..., None], 3, axis=2), depth_m=d, T_world_cam=T, stamp_ns=k * 33_000_000,
                        camera=cam, episode="bench")
    src = MemorySource([f[3] for f in frames])
    out = root / "labels" / "bench.json"
    t_step = best_of(lambda: run_label(root, src, out, cfg, overwrite=True), args.repeats, "step")
    res = run_label(root, src, out, cfg, overwrite=True)
    t_step_art = best_of(lambda: run_label(root, src, out, override(cfg, {"artefacts": True}), overwrite=True), 1, "step_art")
    # the same without the view-support pass (the paper's map: every instance kept)
    t_step_nosup = best_of(lambda: run_label(root, src, out, override(cfg, {"min_view_support": None}), overwrite=True),
                           args.repeats, "step_nosup")
    # the same step with OpenCV's default thread pool (the rest of the run uses --cv-threads)
    prev = cv2.getNumThreads()
    cv2.setNumThreads(CV_DEFAULT_THREADS)
    try:
        best_of(lambda: run_label(root, src, out, cfg, overwrite=True), args.repeats, "step_cv_default")
    finally:
        cv2.setNumThreads(prev)
    # Baseline on the first frames.
    b = frames[: args.baseline_frames]
    t0, c0 = time.perf_counter(), time.process_time()
    dm = DictMap(mcfg)
    for fr in b:
        dm.add_frame(*fr)
    t_bmap, c_bmap = (time.perf_counter() - t0) / len(b), (time.process_time() - c0) / len(b)
    inst = state["inst"]
    t0 = time.perf_counter()
    tree = cKDTree(inst.voxel_centres())
    vi = inst.voxel_instance()
    t_tree = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    base_labels = [kdtree_projection(tree, vi, d, intr, T, inst.voxel_size, cfg.min_area_px(intr.height, intr.width))
                   for d, intr, T, _ in b]
    t_bproj, c_bproj = (time.perf_counter() - t0) / len(b), (time.process_time() - c0) / len(b)
    # Agreement of the two projections (pixels labelled with the same instance / labelled by either).
    agree = []
    for (d, intr, T, _), bl in zip(b, base_labels):
        p = project_frame(state["rs"], d, intr, T, min_area=cfg.min_area_px(intr.height, intr.width))
        ours = p.labels
        theirs = np.full(ours.shape, -1)
        for a in bl:
            theirs[coco_io.rle_to_mask(a["segmentation"])] = a["instance"]
        either = (ours >= 0) | (theirs >= 0)
        agree.append(((ours == theirs) & either).sum() / max(either.sum(), 1))
    ours_pf = (t_map + t_proj) / n
    base_pf = t_bmap + t_bproj
    r = {
        "frames": n, "detections_per_frame": float(np.mean([len(f[3]) for f in frames])),
        "voxels": len(state["vmap"]), "instances": len(inst), "labels": state["labels"],
        "map_update_fps": n / t_map, "codetection_fps": n / t_codet, "instances_ms": 1000 * t_inst,
        "project_fps": n / t_proj, "map_plus_project_fps": 1.0 / ours_pf,
        "label_step_fps": n / t_step, "label_step_with_artefacts_fps": n / t_step_art,
        "artefacts_rate_ratio": t_step / t_step_art,
        "label_step_projections": res.summary.timing.get("projections"),
        "label_step_without_view_support_fps": n / t_step_nosup,
        "instances_dropped_by_view_support": next((x for x in res.summary.notes if x.startswith("view support")), None),
        "label_step_breakdown_s": res.summary.timing,
        "baseline_frames": len(b), "baseline_map_fps": 1.0 / t_bmap, "baseline_project_fps": 1.0 / t_bproj,
        "baseline_kdtree_build_ms": 1000 * t_tree, "baseline_map_plus_project_fps": 1.0 / base_pf,
        "speedup_map_plus_project": base_pf / ours_pf, "speedup_map": t_bmap / (t_map / n),
        "speedup_project": t_bproj / (t_proj / n), "projection_pixel_agreement_with_baseline": float(np.mean(agree)),
        "cpu_time_fps": {"map_update": n / CPU_TIMES["map"], "codetection": n / CPU_TIMES["codet"],
                         "project": n / CPU_TIMES["proj"], "map_plus_project": n / (CPU_TIMES["map"] + CPU_TIMES["proj"]),
                         "label_step": n / CPU_TIMES["step"], "label_step_with_artefacts": n / CPU_TIMES["step_art"],
                         "label_step_without_view_support": n / CPU_TIMES["step_nosup"],
                         "label_step_opencv_default_threads": n / CPU_TIMES["step_cv_default"]},
        "cpu_time_ratios": {"speedup_project_vs_kdtree": c_bproj / (CPU_TIMES["proj"] / n),
                            "speedup_map_vs_dict": c_bmap / (CPU_TIMES["map"] / n),
                            "speedup_map_plus_project_vs_baseline": (c_bmap + c_bproj) / ((CPU_TIMES["map"] + CPU_TIMES["proj"]) / n),
                            "rate_with_artefacts_over_without": CPU_TIMES["step"] / CPU_TIMES["step_art"]},
        "load_average_1min": os.getloadavg()[0],
    }
    print(f"{name}: map {r['map_update_fps']:.1f} fps, co-detection {r['codetection_fps']:.1f} fps, instances "
          f"{r['instances_ms']:.0f} ms, project {r['project_fps']:.1f} fps, label step {r['label_step_fps']:.1f} fps "
          f"({r['label_step_with_artefacts_fps']:.1f} with artefacts); baseline map+project "
          f"{r['baseline_map_plus_project_fps']:.2f} fps -> x{r['speedup_map_plus_project']:.0f} "
          f"(map x{r['speedup_map']:.0f}, project x{r['speedup_project']:.1f}); pixel agreement {r['projection_pixel_agreement_with_baseline']:.3f}; "
          f"CPU-time fps: " + ", ".join(f"{k} {v:.1f}" for k, v in r["cpu_time_fps"].items()) + f"; load {r['load_average_1min']:.1f}")
    return r


def write_md(results: dict, path: Path) -> None:
    lines = [f"# Label step benchmark ({results['source']}, {results['frames']} frames, K = {K})", "",
             "Command: `.venv/bin/python -m benchmarks.bench_label`", "",
             f"OpenCV threads: {results.get('opencv_threads', 'default')} (its default here: "
             f"{results.get('opencv_default_threads', '?')}; the label step with the default is in the CPU-time table).", "",
             f"Machine: {results['machine']['cpus']} CPUs (shared), Python {results['machine']['python']}, numpy {results['machine']['numpy']}.",
             "", "| | 320x240 | 640x480 | target (640x480) |", "|---|---|---|---|"]
    r = results["resolutions"]
    rows = [("map update (frames/s)", "map_update_fps", ">= 50"), ("co-detection sampling (frames/s)", "codetection_fps", ""),
            ("instances + merge + render prep (ms, once)", "instances_ms", ""), ("projection + annotations (frames/s)", "project_fps", ""),
            ("map + projection (frames/s)", "map_plus_project_fps", ""),
            ("whole label step, run_label (frames/s)", "label_step_fps", ">= 50"),
            ("whole label step with artefacts (frames/s)", "label_step_with_artefacts_fps", ""),
            ("rate with artefacts / without", "artefacts_rate_ratio", ">= 0.5"),
            ("whole label step without view support (frames/s)", "label_step_without_view_support_fps", ""),
            ("baseline map + projection (frames/s)", "baseline_map_plus_project_fps", ""),
            ("speed-up map + projection vs baseline", "speedup_map_plus_project", ""),
            ("speed-up map vs per-point Python dict", "speedup_map", ""), ("speed-up projection vs KD-tree", "speedup_project", ">= 20"),
            ("projection pixel agreement with baseline", "projection_pixel_agreement_with_baseline", ">= 0.99"),
            ("detections / voxels / instances", None, "")]
    for title, key, target in rows:
        if key == "cpu":
            continue
        if key is None:
            vals = [f"{r[k]['detections_per_frame']:.1f} / {r[k]['voxels']} / {r[k]['instances']}" for k in ("320x240", "640x480")]
        else:
            vals = [f"{r[k][key]:.3f}" if "agreement" in key else f"{r[k][key]:.2f}" if "ratio" in key
                    else f"{r[k][key]:.1f}" for k in ("320x240", "640x480")]
        lines.append(f"| {title} | {vals[0]} | {vals[1]} | {target} |")
    lines += ["", "Frames/s from process CPU time (the machine's 2 cores are shared with other jobs; wall-clock "
              "numbers above suffer from that, CPU time does not count waiting for a core):", "",
              "| | 320x240 | 640x480 |", "|---|---|---|"]
    for k in r["640x480"]["cpu_time_fps"]:
        lines.append(f"| {k.replace('_', ' ')} | {r['320x240']['cpu_time_fps'][k]:.1f} | {r['640x480']['cpu_time_fps'][k]:.1f} |")
    lines += ["", "Ratios from process CPU time (each measured in this run; the targets are on these):", "",
              "| | 320x240 | 640x480 | target (640x480) |", "|---|---|---|---|"]
    targets = {"speedup_project_vs_kdtree": ">= 20", "rate_with_artefacts_over_without": ">= 0.5"}
    for k in r["640x480"]["cpu_time_ratios"]:
        lines.append(f"| {k.replace('_', ' ')} | {r['320x240']['cpu_time_ratios'][k]:.2f} | {r['640x480']['cpu_time_ratios'][k]:.2f} | "
                     f"{targets.get(k, '')} |")
    lines.append(f"\nLoad average during the run: {r['320x240']['load_average_1min']:.1f} / {r['640x480']['load_average_1min']:.1f} "
                 "(1 min, at the end of each resolution); the machine was shared with other engineers' jobs.")
    lines += ["", "The whole label step includes decoding every depth PNG (once: decoded depth stays in memory between the "
              "map pass and the projection pass, up to `depth_cache_mb`), the co-detection merge and writing the COCO JSON. "
              "The detections (depth segments of the whole view) cover about 95 % of every frame, a worst case for the "
              "projection, whose cost grows with the pixels covered by instances. The baseline is a per-point Python dict "
              "map plus a KD-tree projection (see the script's docstring).", "",
              f"Frames projected by the 640x480 label step: {r['640x480']['label_step_projections'] or 'n/a'} for "
              f"{r['640x480']['frames']} frames ({r['640x480']['instances_dropped_by_view_support']}): a frame is projected "
              "again after the view-support pass when a dropped instance touched it (a splat in the image or a membership "
              "pixel), here every frame. Where the time goes and how far from the 50 frames/s target this is: "
              "`docs/benchmarks.md`.", "",
              f"Target and limit at 640x480: the whole step runs at {r['640x480']['cpu_time_fps']['label_step']:.1f} frames per "
              f"CPU-second against the target of 50 ({r['640x480']['cpu_time_fps']['label_step'] / 50:.2f}x); this input's limit "
              "with the view-support pass is the step without its second projection of every frame, "
              f"{r['640x480']['cpu_time_fps']['label_step_without_view_support']:.1f} (the view-support-off row).", ""]
    path.write_text("\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--baseline-frames", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "label.json")
    ap.add_argument("--cv-threads", type=int, default=1,
                    help="OpenCV threads (default 1: on a shared 2-core machine its pool costs more CPU time than it saves)")
    args = ap.parse_args()
    cv2.setNumThreads(args.cv_threads)
    source, raw = load_frames(args.frames)
    results = {"source": source, "frames": len(raw), "K": K, "config": LabelConfig().to_dict(),
               "opencv_threads": args.cv_threads, "opencv_default_threads": CV_DEFAULT_THREADS,
               "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
                           "processor": platform.processor() or platform.machine()}, "resolutions": {}}
    for name in ("320x240", "640x480"):
        rng = np.random.default_rng(0)
        frames = []
        for depth, intr, T in raw:
            if name == "320x240":
                depth, intr = downsample(depth, intr)
            frames.append((depth, intr, T, world_class_detections(depth, intr, T, rng)))
        results["resolutions"][name] = bench_resolution(name, frames, args)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    write_md(results, args.out.with_suffix(".md"))
    shutil.rmtree(WORK, ignore_errors=True)
    print(f"wrote {args.out} and {args.out.with_suffix('.md')}")


if __name__ == "__main__":
    main()
