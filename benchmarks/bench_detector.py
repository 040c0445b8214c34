"""Detector benchmarks (not run in CI).

1. Fine-tuning step throughput (images/s of forward + backward + SGD step) with the
   Disagreement Reconciliation terms (soft targets + triplet) and without them (plain Mask R-CNN
   losses), on the same micro-batches, interleaved to cancel drift in machine load.
2. ``detect`` throughput (frames/s) with fp32 / bf16 autocast, with and without channels_last,
   and whether bf16 gives the same detections (agreement with fp32 and mAP@50 against ground truth).

3. ``--speed``: ``detect`` frames/s and frames per CPU-second at 640x480 (real frames of
   ``../shared/data/open3d_livingroom``) for ResNet50-FPN Mask R-CNN (the paper's architecture,
   random weights: no COCO weights exist offline) and the compact detector (trained weights), fp32
   against bf16 autocast + channels_last, at several batch sizes, with the agreement of the
   detections (meaningful for the trained compact detector only). Results go to
   ``benchmarks/results/bench_detector_speed.{json,md}``.

Usage::

    python -m benchmarks.bench_detector --data DATASET [--weights CKPT] [--archs compact,r50]
    python -m benchmarks.bench_detector --speed [--weights CKPT] [--speed-frames 4] [--threads 1]

``DATASET`` needs ground truth with ``instance_id`` (e.g. ``lookaround sim testset``; the committed
results use ``test-source-60`` made by ``data_samples/detector/make_compact_detector.sh``); soft
targets are synthesised from it (0.7 on the true class). Results go to ``benchmarks/results/bench_detector.{json,md}``.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.common import ROOT, timed_step

from lookaround_cli.detection.checkpoint import build_from_weights, load_weights
from lookaround_cli.detection.class_map import ClassMap
from lookaround_cli.detection.config import InferenceConfig, LossConfig, default_config
from lookaround_cli.detection.inference import Detector, DetectorInfo, cpu_has_native_bf16
from lookaround_cli.detection.models import build_detector
from lookaround_cli.detection.sampler import InstanceGroupBatchSampler
from lookaround_cli.detection.train_data import LabelledFrames, LabelSource, collate
from lookaround_cli.evaluation.coco_eval import evaluate_boxes
from lookaround_cli.evaluation.predictions import frame_image_ids, frames_to_results
from lookaround_cli.io.dataset import Dataset


def soft_labels(ds: Dataset, out: Path) -> Path:
    """The dataset's ground truth with synthetic soft targets (0.7 true class, 0.1 background, rest spread)."""
    gt = json.loads(ds.annotation_path().read_text())
    k = len(gt["categories"])
    for a in gt["annotations"]:
        p = np.full(k + 1, 0.2 / max(1, k - 1))
        p[0] = 0.1
        p[a["category_id"]] = 0.7
        a["class_probs"] = (p / p.sum()).tolist()
        a.setdefault("score", 0.7)
    out.write_text(json.dumps(gt))
    return out


def make_model(arch: str, weights: str | None, losses: LossConfig):
    if weights:
        return build_from_weights(load_weights(weights), losses, overrides={"frozen_bn": True})
    torch.manual_seed(0)
    return build_detector(default_config(arch, min_size=240, max_size=320), losses)


def bench_finetune(ds: Dataset, arch: str, weights: str | None, steps: int, micro: int, reps: int) -> dict:
    """Per micro-batch, the fastest of ``reps`` timings of one step with each loss set.

    Every timed step starts from the same weights and optimiser state (restored before it), so both
    loss sets do exactly the same work apart from the extra terms; the minimum over repeats removes
    the delays other processes cause on a shared machine, and the two sets are timed alternately.
    """
    with tempfile.TemporaryDirectory() as tmp:
        labels = soft_labels(ds, Path(tmp) / "soft.json")
        data = LabelledFrames([LabelSource(ds.root, labels)], default_config(arch).class_names)
        sampler = InstanceGroupBatchSampler(data.instances(), micro, seed=0)
        batches = [collate([data[i] for i in b]) for b in list(sampler)[:steps]]
    full = LossConfig()
    plain = LossConfig(use_soft=False, use_triplet=False)
    model = make_model(arch, weights, full).train()
    state = {k: v.clone() for k, v in model.state_dict().items()}
    params = [p for p in model.parameters() if p.requires_grad]
    best: dict[str, list[float]] = {"full": [float("inf")] * len(batches), "plain": [float("inf")] * len(batches)}
    anchors = []

    def one_step(lc: LossConfig, imgs, tg, j: int) -> float:
        model.roi_heads.loss_config = lc
        return timed_step(model, state, torch.optim.SGD(params, lr=1e-4, momentum=0.9, weight_decay=1e-5), imgs, tg, j)

    imgs0, tg0 = batches[0]
    one_step(full, imgs0, [{k: v for k, v in t.items() if k != "image_index"} for t in tg0], 0)  # warm-up
    for r in range(reps):
        for j, (imgs, tg) in enumerate(batches):
            tg = [{k: v for k, v in t.items() if k != "image_index"} for t in tg]
            order = (("full", full), ("plain", plain)) if (r + j) % 2 == 0 else (("plain", plain), ("full", full))
            for name, lc in order:
                best[name][j] = min(best[name][j], one_step(lc, imgs, tg, j))
                if name == "full" and r == 0:
                    anchors.append(model.roi_heads.last_terms.get("triplet_anchors", 0))
    ips = {k: micro * len(v) / sum(v) for k, v in best.items()}
    return {"arch": arch, "micro_batch": micro, "batches": len(batches), "repeats": reps,
            "images_per_s_full": round(ips["full"], 3), "images_per_s_plain": round(ips["plain"], 3),
            "overhead_pct": round(100 * (ips["plain"] / ips["full"] - 1), 2),
            "step_s_full": [round(t, 3) for t in best["full"]], "step_s_plain": [round(t, 3) for t in best["plain"]],
            "mean_triplet_anchors": round(float(np.mean(anchors)), 1)}


def _match(a, b) -> tuple[float, float]:
    """Fraction of ``a``'s detections (score >= 0.3) with a same-label detection in ``b`` at IoU >= 0.9,
    and the largest score difference among those."""
    from torchvision.ops import box_iou

    hit, tot, worst = 0, 0, 0.0
    for fa, fb in zip(a, b):
        keep = fa.scores >= 0.3
        tot += int(keep.sum())
        if not keep.any() or len(fb) == 0:
            continue
        iou = box_iou(torch.from_numpy(fa.boxes[keep]), torch.from_numpy(fb.boxes)).numpy()
        same = fa.labels[keep][:, None] == fb.labels[None, :]
        iou = np.where(same, iou, 0)
        j = iou.argmax(1)
        ok = iou[np.arange(len(j)), j] >= 0.9
        hit += int(ok.sum())
        if ok.any():
            worst = max(worst, float(np.abs(fa.scores[keep][ok] - fb.scores[j[ok]]).max()))
    return (hit / tot if tot else 1.0), worst


def bench_detect(ds: Dataset, arch: str, weights: str | None, frames: int, batch: int, reps: int) -> dict:
    images = [ds.load_rgb(i) for i in range(frames)]
    gt = json.loads(ds.annotation_path().read_text())
    ids = frame_image_ids([r.rgb for r in ds.records[:frames]], gt)
    keep_ids = {i for i in ids if i is not None}
    gt_sub = {**gt, "images": [im for im in gt["images"] if im["id"] in keep_ids],
              "annotations": [a for a in gt["annotations"] if a["image_id"] in keep_ids]}
    rows, outputs = [], {}
    for precision, cl in (("fp32", False), ("fp32", True), ("bf16", False), ("bf16", True)):
        if weights:
            det = Detector.from_weights(weights, config=InferenceConfig(batch_size=batch, precision=precision, channels_last=cl, device="cpu"))
        else:
            cfg = default_config(arch, min_size=240, max_size=320)
            torch.manual_seed(0)
            det = Detector(build_detector(cfg), DetectorInfo(cfg, ClassMap.from_names(cfg.class_names, cfg.class_names), "", "random"),
                           InferenceConfig(batch_size=batch, precision=precision, channels_last=cl, device="cpu"))
        det(images[:batch])  # warm-up
        dt = float("inf")
        for _ in range(reps):  # fastest of ``reps`` passes (robust to other processes' load)
            t0 = time.perf_counter()
            out = []
            for b in range(0, frames, batch):
                out.extend(det(images[b:b + batch]))
            dt = min(dt, time.perf_counter() - t0)
        key = f"{precision}{'+channels_last' if cl else ''}"
        outputs[key] = out
        row = {"config": key, "frames_per_s": round(frames / dt, 3), "detections": int(sum(len(o) for o in out)),
               "map50": None, "agree_with_fp32": None, "max_score_diff": None}
        if weights:  # accuracy means something only for trained weights
            res = evaluate_boxes(gt_sub, frames_to_results(out, ids, det.info.class_map.task_names, gt_sub))
            row["map50"] = round(res.map50, 4)
        rows.append(row)
    if weights:
        base = outputs["fp32"]
        for r in rows:
            r["agree_with_fp32"], r["max_score_diff"] = (round(x, 4) for x in _match(base, outputs[r["config"]]))
    return {"arch": arch, "weights": weights, "frames": frames, "batch": batch, "repeats": reps, "rows": rows}


def speed_images(n: int) -> tuple[str, list[np.ndarray]]:
    """``n`` 640x480 RGB frames of the Open3D living room (a smooth synthetic pattern without it)."""
    import cv2

    from benchmarks.common import SHARED_DATA

    files = sorted((SHARED_DATA / "open3d_livingroom" / "image").glob("*.jpg"))[: 7 * n: 7]
    if len(files) == n:
        return "open3d_livingroom", [cv2.cvtColor(cv2.imread(str(f)), cv2.COLOR_BGR2RGB) for f in files]
    y, x = np.mgrid[0:480, 0:640]
    return "synthetic", [np.stack([(x + 9 * i) % 256, (y + 5 * i) % 256, (x + y) % 256], -1).astype(np.uint8) for i in range(n)]


def bench_detect_speed(arch: str, weights: str | None, images: list[np.ndarray], batches: list[int], reps: int) -> dict:
    """frames/s (wall) and frames per CPU-second of fp32 and bf16 + channels_last per batch size, and their agreement."""
    rows, outputs = [], {}
    native = cpu_has_native_bf16()
    for precision, cl in (("fp32", False), ("fp32", True), ("bf16", True)):
        # emulated bf16 (no AVX512-BF16 / AMX) is several times slower: one batch size is enough to show it
        for batch in (batches if precision == "fp32" or native else batches[:1]):
            icfg = InferenceConfig(batch_size=batch, precision=precision, channels_last=cl, device="cpu")
            if weights:
                det = Detector.from_weights(weights, config=icfg)
            else:
                cfg = default_config(arch, min_size=480, max_size=640)
                torch.manual_seed(0)
                det = Detector(build_detector(cfg), DetectorInfo(cfg, ClassMap.from_names(cfg.class_names, cfg.class_names), "", "random"), icfg)
            det(images[:batch])  # warm-up
            wall = cpu = float("inf")
            for _ in range(reps):
                t0, c0 = time.perf_counter(), time.process_time()
                out = []
                for b in range(0, len(images), batch):
                    out.extend(det(images[b:b + batch]))
                wall, cpu = min(wall, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
            key = f"{precision}{'+channels_last' if cl else ''}"
            outputs.setdefault(key, out)
            rows.append({"config": key, "batch": batch, "frames_per_s": round(len(images) / wall, 4),
                         "frames_per_cpu_s": round(len(images) / cpu, 4), "detections": int(sum(len(o) for o in out)),
                         "input_size": [int(det.info.model_config.min_size), int(det.info.model_config.max_size)]})
            print(json.dumps({"arch": arch, **rows[-1]}), flush=True)
    agree, diff = _match(outputs["fp32"], outputs["bf16+channels_last"])
    agree_cl, _ = _match(outputs["fp32"], outputs["fp32+channels_last"])
    best = {k: max((r for r in rows if r["config"] == k), key=lambda r: r["frames_per_cpu_s"]) for k in outputs}
    return {"arch": arch, "weights": weights or "random", "frames": len(images), "repeats": reps, "rows": rows,
            "agreement_bf16_vs_fp32": round(agree, 4), "max_score_diff": round(diff, 4),
            "fp32_detections_scoring_0.3": int(sum(int((o.scores >= 0.3).sum()) for o in outputs["fp32"])),
            "agreement_fp32_channels_last_vs_fp32": round(agree_cl, 4), "cpu_native_bf16": native,
            "speedup_fp32_cl_vs_fp32_cpu": round(best["fp32+channels_last"]["frames_per_cpu_s"] / best["fp32"]["frames_per_cpu_s"], 3),
            "best_batch": {k: v["batch"] for k, v in best.items()},
            "speedup_bf16_cl_vs_fp32_cpu": round(best["bf16+channels_last"]["frames_per_cpu_s"] / best["fp32"]["frames_per_cpu_s"], 3),
            "speedup_bf16_cl_vs_fp32_wall": round(best["bf16+channels_last"]["frames_per_s"] / best["fp32"]["frames_per_s"], 3)}


def speed_main(a: argparse.Namespace) -> None:
    import os

    source, images = speed_images(a.speed_frames)
    res = {"machine": {"python": platform.python_version(), "torch": torch.__version__, "threads": a.threads,
                       "cpu_native_bf16": cpu_has_native_bf16(), "processor": platform.processor() or platform.machine(),
                       "device": "cpu"},
           "images": source, "frames": len(images), "load_average_1min": [round(os.getloadavg()[0], 1)], "detect": []}
    for arch in a.speed_archs.split(","):
        w = a.weights if arch in ("compact", "maskrcnn_mobilenet_v3_fpn") else None
        batches = [int(b) for b in (a.speed_batches if w else a.speed_batches_r50).split(",")]
        res["detect"].append(bench_detect_speed(arch, w, images, batches, a.reps))
        res["load_average_1min"].append(round(os.getloadavg()[0], 1))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{a.speed_name}.json").write_text(json.dumps(res, indent=2) + "\n")
    lines = ["# Detector speed at 640x480 (CPU)", "",
             f"Command: `python -m benchmarks.bench_detector --speed{' --weights ' + a.weights if a.weights else ''} "
             f"--speed-archs {a.speed_archs} --speed-frames {a.speed_frames} --speed-batches {a.speed_batches} "
             f"--speed-batches-r50 {a.speed_batches_r50} --reps {a.reps} --threads {a.threads} --speed-name {a.speed_name}`", "",
             f"Frames: {len(images)} of {source} (640x480). Machine: {res['machine']}; shared with other jobs, 1-min load "
             f"average {', '.join(str(x) for x in res['load_average_1min'])} during the run, so frames per CPU-second "
             "(one torch thread) is the figure to compare; wall-clock frames/s beside it. Every rate is the fastest of "
             "the repeats. No GPU was available: the GPU figures of issue 24 are not measured here.", "",
             "ResNet50-FPN runs with random weights (no COCO weights can be downloaded here), so its detections are "
             "100 low-score boxes per frame and its agreement figure says nothing about accuracy; the agreement of "
             "bf16 with fp32 is measured on the trained compact detector (fraction of the fp32 detections scoring "
             ">= 0.3 that bf16 + channels_last also returns with the same label at box IoU >= 0.9).", ""]
    for d in res["detect"]:
        lines += [f"## {d['arch']} ({d['weights']})", "",
                  f"bf16 + channels_last vs fp32 at each one's best batch: x{d['speedup_bf16_cl_vs_fp32_cpu']} per CPU-second "
                  f"(x{d['speedup_bf16_cl_vs_fp32_wall']} wall; this CPU has native bf16: {d['cpu_native_bf16']}); "
                  f"fp32 + channels_last vs fp32: x{d['speedup_fp32_cl_vs_fp32_cpu']}; best batch {d['best_batch']}; agreement "
                  f"with fp32 (of its {d['fp32_detections_scoring_0.3']} detections scoring >= 0.3): bf16 + channels_last "
                  f"{100 * d['agreement_bf16_vs_fp32']:.1f} % (max score diff {d['max_score_diff']}), "
                  f"fp32 + channels_last {100 * d['agreement_fp32_channels_last_vs_fp32']:.1f} %.", "",
                  "| config | batch | model input (min, max side) | frames/s | frames/CPU-s | detections |", "|---|---:|---|---:|---:|---:|"]
        for r in d["rows"]:
            lines.append(f"| {r['config']} | {r['batch']} | {r['input_size']} | {r['frames_per_s']} | {r['frames_per_cpu_s']} | {r['detections']} |")
        lines.append("")
    (out / f"{a.speed_name}.md").write_text("\n".join(lines))
    print("\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", help="dataset with ground truth (instance ids); needed without --speed")
    ap.add_argument("--speed", action="store_true", help="only the 640x480 detect speed benchmark (part 3)")
    ap.add_argument("--speed-archs", default="compact,r50")
    ap.add_argument("--speed-frames", type=int, default=4)
    ap.add_argument("--speed-batches", default="1,2,4", help="batch sizes of the compact detector")
    ap.add_argument("--speed-batches-r50", default="1,2", help="batch sizes of ResNet50-FPN")
    ap.add_argument("--speed-name", default="bench_detector_speed", help="result file stem under --out")
    ap.add_argument("--weights", default=None, help="compact checkpoint (detect accuracy is meaningful only with trained weights)")
    ap.add_argument("--archs", default="compact", help="architectures for the fine-tuning benchmark, comma-separated")
    ap.add_argument("--detect-archs", default="compact", help="architectures for the detect benchmark (only compact uses --weights)")
    ap.add_argument("--steps", type=int, default=4, help="micro-batches timed per loss set")
    ap.add_argument("--reps", type=int, default=3, help="repeats (the fastest counts)")
    ap.add_argument("--micro-batch", type=int, default=4)
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    if a.speed:
        speed_main(a)
        return
    if not a.data:
        ap.error("--data is required (or pass --speed)")
    ds = Dataset(a.data)
    res = {"machine": {"python": platform.python_version(), "torch": torch.__version__, "threads": a.threads,
                       "cpu_native_bf16": cpu_has_native_bf16(), "processor": platform.processor() or platform.machine()},
           "data": str(a.data), "finetune": [], "detect": []}
    for arch in a.archs.split(","):
        w = a.weights if arch in ("compact", "maskrcnn_mobilenet_v3_fpn") else None
        r = bench_finetune(ds, arch, w, a.steps, a.micro_batch, a.reps)
        print(json.dumps(r))
        res["finetune"].append(r)
    for arch in a.detect_archs.split(","):
        w = a.weights if arch in ("compact", "maskrcnn_mobilenet_v3_fpn") else None
        frames = a.frames if w else min(a.frames, 8)  # random-weight models: speed only, fewer frames
        res["detect"].append(bench_detect(ds, arch, w, frames, a.batch, a.reps))
        print(json.dumps(res["detect"][-1]))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_detector.json").write_text(json.dumps(res, indent=2) + "\n")
    lines = ["# Detector benchmarks", "", f"Command: `python -m benchmarks.bench_detector --data {a.data}"
             f"{' --weights ' + a.weights if a.weights else ''} --archs {a.archs} --detect-archs {a.detect_archs} "
             f"--steps {a.steps} --reps {a.reps} --threads {a.threads}`", "",
             "Every rate is the fastest of the repeats (other processes share this machine's 2 cores).", "",
             "Agreement: fraction of the fp32 detections scoring >= 0.3 that the other configuration also returns "
             "(same label, IoU >= 0.9); max score diff over those. R50 detect runs with random weights (100 "
             "detections per frame, so mask pasting weighs more than with a trained model).", "",
             f"Machine: {res['machine']}", "", "## Fine-tuning step (forward + backward + SGD step)", "",
             "| arch | micro-batch | images/s, all losses | images/s, plain Mask R-CNN | extra cost | triplet anchors / step |",
             "|---|---:|---:|---:|---:|---:|"]
    for r in res["finetune"]:
        lines.append(f"| {r['arch']} | {r['micro_batch']} | {r['images_per_s_full']} | {r['images_per_s_plain']} | "
                     f"{r['overhead_pct']} % | {r['mean_triplet_anchors']} |")

    def fmt(x, pct=False):
        return "n/a" if x is None else (f"{100 * x:.2f}" if pct else f"{x}")

    for d in res["detect"]:
        lines += ["", f"## detect ({d['arch']}, {'weights ' + d['weights'] if d['weights'] else 'random weights'}, "
                  f"{d['frames']} frames of 320x240, batch {d['batch']})", "",
                  "| config | frames/s | mAP@50 vs GT | detections | agreement with fp32 (%) | max score diff |",
                  "|---|---:|---:|---:|---:|---:|"]
        for r in d["rows"]:
            lines.append(f"| {r['config']} | {r['frames_per_s']} | {fmt(r['map50'], True)} | {r['detections']} | "
                         f"{fmt(r['agree_with_fp32'], True)} | {fmt(r['max_score_diff'])} |")
    lines.append("")
    (out / "bench_detector.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
