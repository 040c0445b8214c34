"""Ingest throughput and memory on a large generated bag.

Generates a ROS 1 bag (or ROS 2 MCAP bag with ``--storage mcap``) of 640x480 RGB-D at 30 Hz
(``rgb8`` colour, ``16UC1`` aligned depth, CameraInfo, TF map->odom->base_link at 100 Hz and
static base_link->optical), then measures in one run:

* the bare speed of rosbags reading and deserialising every message of the bag (the baseline),
* ``lookaround ingest`` on the same bag (in a child process, so its peak RSS is measured alone),

and reports frames/s, the ratio ingest/baseline (target >= 0.5) and the peak RSS of the ingest
(target < 1 GB). Results go to ``benchmarks/results/ingest.json`` and ``ingest.md``.

Usage::

    .venv/bin/python benchmarks/bench_ingest.py --gb 2.0
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lookaround_cli import __version__  # noqa: E402
from lookaround_cli.geometry.camera import Intrinsics  # noqa: E402
from lookaround_cli.geometry.se3 import make_transform  # noqa: E402
from lookaround_cli.io.rosbag_writer import RosLogWriter  # noqa: E402

S = 1_000_000_000
W, H = 640, 480
FRAME_BYTES = W * H * 3 + W * H * 2


def synth_frame(i: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A smooth, textured frame (so codecs behave as on camera images, not on white noise)."""
    x = np.linspace(0, 1, W, dtype=np.float32)[None, :]
    y = np.linspace(0, 1, H, dtype=np.float32)[:, None]
    ph = i * 0.05
    rgb = np.stack([128 + 100 * np.sin(6 * x + ph) * np.cos(4 * y), 128 + 90 * np.cos(5 * y - ph) + 0 * x,
                    128 + 80 * np.sin(3 * (x + y) + 2 * ph)], axis=-1)
    rgb = np.clip(rgb + rng.normal(0, 4, rgb.shape), 0, 255).astype(np.uint8)
    depth = 1.5 + 1.5 * x + 0.5 * y + 0.2 * np.sin(8 * x + ph)
    depth_mm = np.rint(depth * 1000 + rng.normal(0, 3, (H, W))).astype(np.uint16)
    depth_mm[:, :8] = 0
    return rgb, depth_mm


def generate(path: Path, gb: float, storage: str) -> int:
    n = int(gb * 1e9 / FRAME_BYTES)
    intr = Intrinsics(525.0, 525.0, 319.5, 239.5, W, H)
    optical = make_transform(np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float).T, np.array([0.1, 0, 0.9]))
    rng = np.random.default_rng(0)
    t0 = 1_700_000_000 * S
    # A pool of 30 distinct frames reused cyclically keeps generation fast; content is not what is measured.
    pool = [synth_frame(i, rng) for i in range(30)]
    with RosLogWriter(path, storage=storage) as w:
        w.write_tf(t0, [("base_link", "camera_color_optical_frame", optical)], static=True)
        tf_k = 0
        for i in range(n):
            ts = t0 + i * S // 30
            while t0 + tf_k * S // 100 <= ts + S // 100:
                t = tf_k / 100
                T = make_transform(Rotation.from_euler("z", 0.2 * t).as_matrix(), np.array([0.3 * t, 0.1 * np.sin(t), 0]))
                w.write_tf(t0 + tf_k * S // 100, [("map", "odom", np.eye(4)), ("odom", "base_link", T)])
                tf_k += 1
            rgb, d = pool[i % len(pool)]
            w.write_camera_info("/camera/color/camera_info", ts, "camera_color_optical_frame", intr)
            w.write_image("/camera/color/image_raw", ts, "camera_color_optical_frame", rgb, "rgb8")
            w.write_image("/camera/aligned_depth_to_color/image_raw", ts, "camera_color_optical_frame", d, "16UC1")
    return n


def bare_read(path: Path) -> tuple[float, int]:
    """Seconds to read + deserialise every message with rosbags, and the number of colour frames."""
    from rosbags.highlevel import AnyReader

    t = time.perf_counter()
    n = 0
    with AnyReader([path]) as r:
        for conn, _, raw in r.messages():
            r.deserialize(raw, conn.msgtype)
            n += conn.topic == "/camera/color/image_raw"
    return time.perf_counter() - t, n


def run_ingest(path: Path, out: Path, extra: list[str]) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of ``lookaround ingest`` in a child process."""
    cmd = [sys.executable, "-m", "lookaround_cli", "ingest", str(path), "--out", str(out), "--overwrite", *extra]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    rss_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return wall, rss_mb


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gb", type=float, default=2.0, help="bag size to generate (GB)")
    ap.add_argument("--storage", default="ros1", choices=["ros1", "mcap", "sqlite3"])
    ap.add_argument("--work", type=Path, default=ROOT / "benchmarks" / "_work")
    ap.add_argument("--keep", action="store_true", help="keep the generated bag")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    bag = args.work / ("bench.bag" if args.storage == "ros1" else f"bench_{args.storage}")
    if bag.exists():
        shutil.rmtree(bag) if bag.is_dir() else bag.unlink()
    t = time.perf_counter()
    n = generate(bag, args.gb, args.storage)
    gen_s = time.perf_counter() - t
    size = sum(p.stat().st_size for p in ([bag] if bag.is_file() else bag.iterdir()))
    print(f"generated {n} frames, {size / 1e9:.2f} GB in {gen_s:.1f} s")
    # Warm the page cache once so neither measurement pays the first disk read.
    bare_read(bag)
    base_s, frames = bare_read(bag)
    print(f"rosbags read+deserialise: {base_s:.1f} s = {frames / base_s:.1f} frames/s")
    results = {}
    variants = {"jpg, depth png level 1 (default)": [], "jpg, depth png level 0": ["--depth-png-level", "0"],
                "png colour, depth level 1": ["--rgb-format", "png"]}
    for name, extra in variants.items():
        wall, rss = run_ingest(bag, args.work / "ds", extra)
        results[name] = {"wall_s": round(wall, 2), "frames_per_s": round(frames / wall, 2),
                         "ratio_to_rosbags": round(base_s / wall, 3), "peak_rss_mb": round(rss, 1)}
        print(f"ingest ({name}): {wall:.1f} s = {frames / wall:.1f} frames/s, ratio {base_s / wall:.2f}, peak RSS {rss:.0f} MB")
    report = {
        "tool": f"lookaround {__version__}", "python": platform.python_version(), "machine": platform.machine(),
        "cpus": __import__("os").cpu_count(), "storage": args.storage, "frames": frames, "bag_bytes": size,
        "resolution": [W, H], "rosbags_read_deserialise_s": round(base_s, 2),
        "rosbags_frames_per_s": round(frames / base_s, 2), "ingest": results,
        "targets": {"ratio_to_rosbags": ">= 0.5", "peak_rss_mb": "< 1024"},
    }
    res = ROOT / "benchmarks" / "results"
    res.mkdir(parents=True, exist_ok=True)
    (res / f"ingest_{args.storage}.json").write_text(json.dumps(report, indent=2) + "\n")
    md = [f"# Ingest benchmark ({args.storage}, {size / 1e9:.2f} GB, {frames} frames 640x480 RGB-D @30 Hz + TF 100 Hz)", "",
          f"Command: `.venv/bin/python benchmarks/bench_ingest.py --gb {args.gb} --storage {args.storage}`", "",
          f"rosbags read + deserialise (baseline): {frames / base_s:.1f} frames/s", "",
          "| colour format | frames/s | ratio to baseline (target >= 0.5) | peak RSS MB (target < 1024) |", "|---|---|---|---|"]
    for name, r in results.items():
        md.append(f"| {name} | {r['frames_per_s']} | {r['ratio_to_rosbags']} | {r['peak_rss_mb']} |")
    (res / f"ingest_{args.storage}.md").write_text("\n".join(md) + "\n")
    if not args.keep:
        shutil.rmtree(args.work, ignore_errors=True)


if __name__ == "__main__":
    main()
