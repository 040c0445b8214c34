"""Ingest throughput and memory on a large generated bag, against the codec limit.

Generates a ROS 1 bag (or ROS 2 MCAP bag with ``--storage mcap``) of 640x480 RGB-D at 30 Hz
(``rgb8`` colour, ``16UC1`` aligned depth, CameraInfo, TF map->odom->base_link at 100 Hz and
static base_link->optical), then measures in one run:

* the codec limit (the baseline, issue 24): encoding the same frames' JPEG (quality 95, from RGB)
  and 16-bit depth PNG with ingest's settings on all cores (a thread per core, OpenCV releases
  the GIL), with no reading, pairing or TF: ingest cannot be faster than this;
* ``lookaround ingest`` on the same bag (in a child process, so its peak RSS is measured alone),
  with the default depth PNG level 1 and with level 0, each against the limit at its setting;
* the bare speed of rosbags reading and deserialising every message of the bag (for reference:
  a memory copy, the wrong yardstick for an encoder);
* a depth codec table: encode / decode ms per frame, size and losslessness of each PNG setting
  (and, for reference, TIFF) on the bag's depth frames and on real depth
  (``../shared/data/open3d_livingroom`` when present).

Targets: ingest >= 0.8x the codec limit, peak RSS < 1 GB, a lossless depth setting >= 2x faster
to encode than the default. Results go to ``benchmarks/results/ingest_<storage>.json`` and ``.md``.

Usage::

    .venv/bin/python -m benchmarks.bench_ingest --gb 2.0
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from benchmarks.common import ROOT, SHARED_DATA

from lookaround_cli import __version__
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.geometry.se3 import make_transform
from lookaround_cli.io.rosbag_writer import RosLogWriter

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


def run_ingest(path: Path, out: Path, extra: list[str]) -> tuple[float, float, float]:
    """Wall seconds, CPU seconds (user + system) and peak RSS (MB) of ``lookaround ingest`` in a child process."""
    cmd = [sys.executable, "-m", "lookaround_cli", "ingest", str(path), "--out", str(out), "--overwrite", *extra]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    # ru_maxrss of RUSAGE_CHILDREN is the largest child so far: run the lightest variant first
    return wall, cpu, after.ru_maxrss / 1024


def _depth_params(level: int) -> list[int]:
    """The depth PNG parameters ingest uses (``encode_depth_png``)."""
    return [cv2.IMWRITE_PNG_COMPRESSION, int(level),
            cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE if level == 0 else cv2.IMWRITE_PNG_FILTER_SUB]


def codec_limit(pool: list[tuple[np.ndarray, np.ndarray]], n: int, level: int, workers: int) -> tuple[float, float]:
    """Frames/s and CPU ms per frame of encoding ``n`` frames' JPEG (q95) + depth PNG on ``workers`` threads."""
    jpg = [cv2.IMWRITE_JPEG_QUALITY, 95]
    dp = _depth_params(level)

    def one(i: int) -> int:
        rgb, d = pool[i % len(pool)]
        a = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), jpg)[1]
        b = cv2.imencode(".png", d, dp)[1]
        return a.size + b.size

    c0, t0 = time.process_time(), time.perf_counter()
    with ThreadPoolExecutor(max_workers=workers) as ex:
        list(ex.map(one, range(n), chunksize=16))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return n / wall, 1000 * cpu / n


def codec_table(sets: dict[str, list[np.ndarray]]) -> dict[str, dict[str, dict]]:
    """Per depth set and codec setting: encode / decode ms per frame (one thread), KB, lossless."""
    settings: dict[str, tuple[str, list[int]]] = {f"png level {lv}" + (" (default)" if lv == 1 else ""): (".png", _depth_params(lv))
                                                   for lv in (1, 0, 2, 3, 6, 9)}
    settings["png level 1, OpenCV's default filter"] = (".png", [cv2.IMWRITE_PNG_COMPRESSION, 1])
    settings["png level 1, sub filter, RLE strategy"] = (".png", _depth_params(1) + [cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE])
    settings["png level 1, sub filter, Huffman only"] = (".png", _depth_params(1) + [cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY])
    settings["tiff uncompressed (not a dataset format)"] = (".tiff", [cv2.IMWRITE_TIFF_COMPRESSION, 1])
    settings["tiff LZW + predictor (not a dataset format)"] = (".tiff", [cv2.IMWRITE_TIFF_COMPRESSION, 5, cv2.IMWRITE_TIFF_PREDICTOR, 2])
    out: dict[str, dict[str, dict]] = {}
    prev = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for set_name, frames in sets.items():
            rows: dict[str, dict] = {}
            for name, (ext, params) in settings.items():
                enc = np.inf
                for _ in range(3):
                    c = time.process_time()
                    bufs = [cv2.imencode(ext, d, params)[1] for d in frames]
                    enc = min(enc, time.process_time() - c)
                c = time.process_time()
                back = [cv2.imdecode(b, cv2.IMREAD_UNCHANGED) for b in bufs]
                dec = time.process_time() - c
                rows[name] = {"encode_ms": round(1000 * enc / len(frames), 3), "decode_ms": round(1000 * dec / len(frames), 3),
                              "kb": round(float(np.mean([b.size for b in bufs])) / 1024, 1),
                              "lossless": all(np.array_equal(a, b) for a, b in zip(frames, back))}
            ref = rows["png level 1 (default)"]
            for r in rows.values():
                r["encode_speedup_vs_default"] = round(ref["encode_ms"] / max(r["encode_ms"], 1e-9), 2)
                r["size_vs_default"] = round(r["kb"] / ref["kb"], 2)
            out[set_name] = rows
    finally:
        cv2.setNumThreads(prev)
    return out


def real_depth(n: int = 30) -> list[np.ndarray]:
    """The first ``n`` depth PNGs of the Open3D living-room recording (empty without it)."""
    d = SHARED_DATA / "open3d_livingroom" / "depth"
    files = sorted(d.glob("*.png"))[:n] if d.is_dir() else []
    return [cv2.imread(str(f), cv2.IMREAD_UNCHANGED) for f in files]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gb", type=float, default=2.0, help="bag size to generate (GB)")
    ap.add_argument("--storage", default="ros1", choices=["ros1", "mcap", "sqlite3"])
    ap.add_argument("--work", type=Path, default=ROOT / "benchmarks" / "_work" / "ingest")
    ap.add_argument("--keep", action="store_true", help="keep the generated bag")
    ap.add_argument("--png-colour", action="store_true", help="also ingest with PNG colour (slow)")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    bag = args.work / ("bench.bag" if args.storage == "ros1" else f"bench_{args.storage}")
    if bag.exists():
        shutil.rmtree(bag) if bag.is_dir() else bag.unlink()
    load = [os.getloadavg()[0]]
    t = time.perf_counter()
    n = generate(bag, args.gb, args.storage)
    gen_s = time.perf_counter() - t
    size = sum(p.stat().st_size for p in ([bag] if bag.is_file() else bag.iterdir()))
    print(f"generated {n} frames, {size / 1e9:.2f} GB in {gen_s:.1f} s")
    rng = np.random.default_rng(0)
    pool = [synth_frame(i, rng) for i in range(30)]  # the frames generate() wrote, in its order
    cores = os.cpu_count() or 1
    # Write the generated bag out first (ingest would otherwise wait on its writeback), then warm the
    # page cache once so neither measurement pays the first disk read.
    os.sync()
    bare_read(bag)
    base_s, frames = bare_read(bag)
    print(f"rosbags read+deserialise: {base_s:.1f} s = {frames / base_s:.1f} frames/s")
    variants = {"jpg, depth png level 0": (["--depth-png-level", "0"], 0),
                "jpg, depth png level 1 (default)": ([], 1)}
    if args.png_colour:
        variants["png colour, depth level 1"] = (["--rgb-format", "png"], None)
    results = {}
    for name, (extra, level) in variants.items():
        limit = cpu_ms = None
        if level is not None:
            limit, cpu_ms = codec_limit(pool, frames, level, cores)
        wall, cpu, rss = run_ingest(bag, args.work / "ds", extra + ["--workers", str(cores)])
        load.append(os.getloadavg()[0])
        results[name] = {"wall_s": round(wall, 2), "frames_per_s": round(frames / wall, 2),
                         "cpu_ms_per_frame": round(1000 * cpu / frames, 2),
                         "codec_limit_frames_per_s": None if limit is None else round(limit, 2),
                         "codec_cpu_ms_per_frame": None if cpu_ms is None else round(cpu_ms, 2),
                         "ratio_to_codec_limit": None if limit is None else round(frames / wall / limit, 3),
                         "cpu_ratio_to_codec": None if cpu_ms is None else round(cpu_ms / (1000 * cpu / frames), 3),
                         "ratio_to_rosbags": round(base_s / wall, 3), "peak_rss_mb": round(rss, 1)}
        print(f"ingest ({name}): {frames / wall:.1f} frames/s, codec limit {limit or float('nan'):.1f} frames/s "
              f"(ratio {results[name]['ratio_to_codec_limit']}), CPU {1000 * cpu / frames:.1f} ms/frame vs codec "
              f"{cpu_ms or float('nan'):.1f}, peak RSS {rss:.0f} MB")
    sets = {"bag frames (synthetic)": [d for _, d in pool]}
    real = real_depth()
    if real:
        sets["open3d_livingroom (real)"] = real
    table = codec_table(sets)
    load.append(os.getloadavg()[0])
    report = {
        "tool": f"lookaround {__version__}", "python": platform.python_version(), "machine": platform.machine(),
        "cpus": cores, "storage": args.storage, "frames": frames, "bag_bytes": size,
        "resolution": [W, H], "rosbags_read_deserialise_s": round(base_s, 2),
        "rosbags_frames_per_s": round(frames / base_s, 2), "ingest": results, "depth_codecs": table,
        "load_average_1min": [round(x, 1) for x in load],
        "targets": {"ratio_to_codec_limit": ">= 0.8", "peak_rss_mb": "< 1024", "depth_encode_speedup": ">= 2 (lossless)"},
    }
    res = ROOT / "benchmarks" / "results"
    res.mkdir(parents=True, exist_ok=True)
    (res / f"ingest_{args.storage}.json").write_text(json.dumps(report, indent=2) + "\n")
    (res / f"ingest_{args.storage}.md").write_text(render_md(report, args))
    if not args.keep:
        shutil.rmtree(args.work, ignore_errors=True)


def render_md(r: dict, args: argparse.Namespace) -> str:
    md = [f"# Ingest benchmark ({r['storage']}, {r['bag_bytes'] / 1e9:.2f} GB, {r['frames']} frames 640x480 RGB-D @30 Hz + TF 100 Hz)", "",
          f"Command: `.venv/bin/python -m benchmarks.bench_ingest --gb {args.gb} --storage {args.storage}`", "",
          f"Machine: {r['cpus']} CPUs, shared with other jobs (1-min load average during the run: "
          f"{', '.join(str(x) for x in r['load_average_1min'])}); ingest ran with `--workers {r['cpus']}`.", "",
          "The limit is the codec: encoding the same frames' JPEG (q95) and 16-bit depth PNG with ingest's settings "
          f"on all {r['cpus']} cores, nothing read, paired or looked up. Ingest and its limit are measured back to back "
          "in the same run; the CPU-time ratio (codec CPU ms / ingest CPU ms per frame) is the steadier figure on a "
          f"loaded machine. For reference, rosbags' bare read + deserialise runs at {r['rosbags_frames_per_s']} frames/s.", "",
          "| depth setting | ingest frames/s | codec limit frames/s | ratio (target >= 0.8) | ingest CPU ms/frame | codec CPU ms/frame | CPU ratio | peak RSS MB (target < 1024) |",
          "|---|---|---|---|---|---|---|---|"]
    for name, x in r["ingest"].items():
        md.append(f"| {name} | {x['frames_per_s']} | {x['codec_limit_frames_per_s']} | {x['ratio_to_codec_limit']} | "
                  f"{x['cpu_ms_per_frame']} | {x['codec_cpu_ms_per_frame']} | {x['cpu_ratio_to_codec']} | {x['peak_rss_mb']} |")
    md += ["", "TF interpolation is plain float arithmetic since issue 24's last round (`geometry/tf_tree.py`, "
           "`slerp_quat`, instead of scipy's `Slerp`): every pose of a 300-frame ingest of this bag agrees with the "
           "starting commit's to 4.4e-16 (155 of 300 bit for bit; the TF test checks 1e-12 against scipy), all images "
           "are byte-identical. What is left outside the codec, and the A/B against the starting commit: "
           "`docs/benchmarks.md`, \"Ingest\"."]
    for set_name, rows in r["depth_codecs"].items():
        md += ["", f"## Depth codecs on {set_name} (one thread, per 640x480 frame)", "",
               "| setting | encode ms | encode speed-up vs default | decode ms | KB | size vs default | lossless |",
               "|---|---|---|---|---|---|---|"]
        for name, x in rows.items():
            md.append(f"| {name} | {x['encode_ms']} | {x['encode_speedup_vs_default']} | {x['decode_ms']} | {x['kb']} | "
                      f"{x['size_vs_default']} | {x['lossless']} |")
    return "\n".join(md) + "\n"


if __name__ == "__main__":
    main()
