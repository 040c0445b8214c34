"""Benchmark: simulator rendering speed at 320x240, against a plain per-pixel numpy ray tracer.

What is timed (per frame, random navigable viewpoints with random headings in generated
apartments, ``threads=0`` = all cores):

- ``raycast``: ray generation + ``RaycastingScene.cast_rays`` only;
- ``depth+labels``: the renderer without shading (depth, instance and class ids);
- ``shaded``: + colour (Lambert + ambient + window light, procedural textures, tone mapping);
- ``shaded+shadows``: + one shadow ray per pixel towards the room's lamp;
- ``observation``: a full simulator observation (the scene style's shading and sensor noise);
- ``observation+turn``: the same one frame after a 30 degree turn (the ``viewdep`` styles' motion
  blur; identical to ``observation`` for the other styles, which have no shutter time).

The ``viewdep-source`` / ``viewdep-target`` scenes (the view-dependent family: gloss and mirror
reflections, auto-exposure, white balance, glare, motion blur) run in the same pass as the old
styles, so their ratio to ``source`` is measured under the same load.

Baseline: a plain numpy ray tracer that tests every pixel's ray against every triangle
(Moller-Trumbore, vectorised over triangles, the straightforward way without an acceleration
structure), with the same Lambert shading; run on a reduced image and scaled to 320x240 (its cost
is exactly linear in pixels). Its depth is checked against ``RaycastingScene``.

Scaling: the scene's triangles are split 1 -> 4 repeatedly (same image, 4x the triangles each
time); the exponent ``b`` of ``time ~ triangles^b`` shows the growth is sub-linear (b << 1).

Each figure is the best of ``--repeats`` passes over the viewpoints (other jobs on a shared
machine only ever slow a pass down); the median pass is reported too.

Run: ``.venv/bin/python -m benchmarks.bench_render [--frames 40] [--repeats 5]``
Writes ``benchmarks/results/render.json`` and ``benchmarks/results/render.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT

from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.sim.generator import generate_apartment
from lookaround_cli.sim.renderer import RenderConfig, Renderer, camera_rays, rotate_rays
from lookaround_cli.sim.scene import Scene
from lookaround_cli.sim.simulator import SimConfig, Simulator


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def viewpoints(scene: Scene, sim: Simulator, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    xy = scene.nav.sample(rng, 0.18, n)
    yaw = rng.uniform(-math.pi, math.pi, n)
    from lookaround_cli.core.robot import AgentState

    return [sim.camera_pose(AgentState(float(p[0]), float(p[1]), float(a))) for p, a in zip(xy, yaw)]


def timed(fn, poses: list[np.ndarray], repeats: int) -> dict:
    """Wall-clock frames/s (best and median pass) and CPU time per frame (all threads, best pass)."""
    fn(poses[0])  # warm-up (BVH build, caches)
    fps, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        for T in poses:
            fn(T)
        fps.append(len(poses) / (time.perf_counter() - t))
        cpu.append((time.process_time() - c) / len(poses))
    return {"fps_best": round(max(fps), 1), "fps_median": round(float(np.median(fps)), 1),
            "ms_best": round(1000.0 / max(fps), 2), "cpu_ms": round(1000.0 * min(cpu), 2)}


def _turn(deg: float) -> np.ndarray:
    """(4, 4) rotation about the optical y axis (a turn of the robot) by ``deg`` degrees."""
    a = math.radians(deg)
    T = np.eye(4)
    T[0, 0], T[0, 2], T[2, 0], T[2, 2] = math.cos(a), math.sin(a), -math.sin(a), math.cos(a)
    return T


def numpy_trace(V: np.ndarray, F: np.ndarray, origin: np.ndarray, dirs: np.ndarray, chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel brute force: every ray against every triangle (Moller-Trumbore). Returns t, triangle."""
    v0 = V[F[:, 0]].astype(np.float64)
    e1 = V[F[:, 1]] - v0
    e2 = V[F[:, 2]] - v0
    t_out = np.full(len(dirs), np.inf)
    tri_out = np.full(len(dirs), -1)
    s = origin - v0  # (M, 3)
    for a in range(0, len(dirs), chunk):
        d = dirs[a:a + chunk].astype(np.float64)  # (R, 3)
        p = np.cross(d[:, None, :], e2[None, :, :])  # (R, M, 3)
        det = np.einsum("rmk,mk->rm", p, e1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            u = np.einsum("rmk,mk->rm", p, s) * inv
            q = np.cross(s, e1)  # (M, 3)
            v = np.einsum("rk,mk->rm", d, q) * inv
            t = np.einsum("mk,mk->m", e2, q)[None, :] * inv
        ok = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6)
        t = np.where(ok, t, np.inf)
        k = np.argmin(t, axis=1)
        t_out[a:a + chunk] = t[np.arange(len(d)), k]
        tri_out[a:a + chunk] = np.where(np.isfinite(t_out[a:a + chunk]), k, -1)
    return t_out, tri_out


def numpy_baseline(scene: Scene, poses: list[np.ndarray], intr_small: Intrinsics, frames: int) -> dict:
    """Time the brute-force tracer (with Lambert shading) on a small image; scale to 320x240."""
    V, F = scene.vertices.astype(np.float64), scene.triangles
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    base = np.array([m.rgb for m in scene.materials])[scene.tri_material]
    dcam = camera_rays(intr_small).astype(np.float64)
    r = Renderer(scene)
    max_err, total = 0.0, 0.0
    for T in poses[:frames]:
        dirs = dcam @ T[:3, :3].T
        t0 = time.perf_counter()
        t, tri = numpy_trace(V, F, T[:3, 3], dirs)
        hit = tri >= 0
        light = np.abs(np.einsum("ij,ij->i", n[tri[hit]], dirs[hit] / np.linalg.norm(dirs[hit], axis=1, keepdims=True)))
        rgb = np.zeros((len(t), 3))
        rgb[hit] = base[tri[hit]] * (0.3 + 0.7 * light)[:, None]
        total += time.perf_counter() - t0
        ref = r.render(T, intr_small, shading=False).depth.reshape(-1)
        both = hit & (ref > 0)
        if both.any():
            max_err = max(max_err, float(np.max(np.abs(t[both] - ref[both]))))
    per_frame_small = total / frames
    scale = (320 * 240) / (intr_small.width * intr_small.height)
    return {"image": f"{intr_small.width}x{intr_small.height}", "frames": frames, "s_per_frame_small": round(per_frame_small, 3),
            "s_per_frame_320x240": round(per_frame_small * scale, 2), "fps_320x240": round(1.0 / (per_frame_small * scale), 3),
            "max_depth_difference_m": max_err, "triangles": int(len(F))}


def subdivide(scene: Scene) -> Scene:
    """Split every triangle into four (same surface, 4x the triangles)."""
    V, F = scene.vertices, scene.triangles
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
    tris = np.stack([np.stack(t, 1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))], 1).reshape(-1, 3, 3)
    nv = tris.reshape(-1, 3).astype(np.float32)
    nf = np.arange(len(nv), dtype=np.int32).reshape(-1, 3)
    rep = np.repeat(np.arange(len(F)), 4)
    return Scene(nv, nf, scene.tri_instance[rep], scene.tri_material[rep], scene.instances, scene.materials, scene.classes,
                 scene.lights, scene.lighting, scene.camera, scene.depth_noise, scene.color_noise, scene.floor_z, scene.nav,
                 scene.rooms, scene.meta)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline-frames", type=int, default=2)
    ap.add_argument("--levels", type=int, default=3, help="subdivision levels for the scaling test")
    ap.add_argument("--styles", default="source:1,target:3,viewdep-source:1,viewdep-target:3",
                    help="comma-separated STYLE:SEED scenes to time")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args()
    import open3d as o3d

    info = {"cpu": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
            "open3d": o3d.__version__, "load_average_before": os.getloadavg()}
    results: dict = {"machine": info, "image": "320x240", "frames": args.frames, "repeats": args.repeats, "scenes": {}}
    for style, seed in ((a, int(b)) for a, b in (x.split(":") for x in args.styles.split(","))):
        scene = generate_apartment(seed, style)
        sim = Simulator(scene, SimConfig(width=320, height=240, seed=0))
        poses = viewpoints(scene, sim, args.frames, seed)
        intr = sim.intrinsics
        r = Renderer(scene, RenderConfig(threads=0))
        dcam = r.rays_for(intr)

        def raycast(T, r=r, dcam=dcam):
            d = rotate_rays(dcam, T[:3, :3])
            rays = np.empty((len(d), 6), np.float32)
            rays[:, :3] = T[:3, 3]
            rays[:, 3:] = d
            r.rc.cast_rays(o3d.core.Tensor.from_numpy(rays))

        modes = {
            "raycast": raycast,
            "depth+labels": lambda T, r=r, intr=intr: r.render(T, intr, shading=False),
            "shaded": lambda T, r=r, intr=intr: r.render(T, intr, shading=True, shadows=False),
            "shaded+shadows": lambda T, r=r, intr=intr: r.render(T, intr, shading=True, shadows=True),
            "observation": lambda T, sim=sim: sim.render_at(T),
            "observation+turn": lambda T, sim=sim: sim.render_at(T, prev_T_world_cam=T @ _turn(30.0)),
        }
        res = {"triangles": int(len(scene.triangles)), "style_shadows": scene.lighting.shadows,
               "hfov_deg": sim.hfov_deg, "modes": {}}
        for name, fn in modes.items():
            res["modes"][name] = timed(fn, poses, args.repeats)
            print(style, name, res["modes"][name], flush=True)
        # What two otherwise idle cores would do: the ray cast runs on both (its CPU time halves in
        # wall-clock terms), the numpy shading on one.
        cast_cpu = res["modes"]["raycast"]["cpu_ms"]
        res["idle_estimate_fps"] = {k: round(1000.0 / (cast_cpu / 2 + max(res["modes"][k]["cpu_ms"] - cast_cpu, 0.0)), 1)
                                    for k in ("raycast", "depth+labels", "shaded", "observation", "observation+turn")}
        if style == "source":
            small = Intrinsics.from_hfov(math.radians(sim.hfov_deg), 40, 30)
            res["numpy_baseline"] = numpy_baseline(scene, poses, small, args.baseline_frames)
            print("numpy baseline", res["numpy_baseline"], flush=True)
            scaling = []
            sc = scene
            for level in range(args.levels + 1):
                rr = Renderer(sc, RenderConfig(threads=0))
                t = timed(lambda T, rr=rr: rr.render(T, intr, shading=True, shadows=False), poses[:20], max(2, args.repeats - 2))
                scaling.append({"triangles": int(len(sc.triangles)), **t})
                print("scaling", scaling[-1], flush=True)
                if level < args.levels:
                    sc = subdivide(sc)
            tri = np.array([s["triangles"] for s in scaling], float)
            ms = np.array([s["ms_best"] for s in scaling], float)
            slope = float(np.polyfit(np.log(tri), np.log(ms), 1)[0])
            res["scaling"] = {"levels": scaling, "exponent": round(slope, 3),
                              "time_ratio": round(float(ms[-1] / ms[0]), 2), "triangle_ratio": round(float(tri[-1] / tri[0]), 1)}
        results["scenes"][f"{style}-seed{seed}"] = res
    info["load_average_after"] = os.getloadavg()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "render.json").write_text(json.dumps(results, indent=2) + "\n")
    (args.out / "render.md").write_text(markdown(results))
    print(markdown(results))


def markdown(r: dict) -> str:
    m = r["machine"]
    lines = ["# Simulator rendering benchmark", "",
             f"`{' '.join(['.venv/bin/python', '-m', 'benchmarks.bench_render', '--frames', str(r['frames']), '--repeats', str(r['repeats'])])}`", "",
             f"Machine: {m['cpu']}, {m['cores']} cores (shared with other jobs; load average {m['load_average_before'][0]:.2f} before, "
             f"{m['load_average_after'][0]:.2f} after), numpy {m['numpy']}, open3d {m['open3d']}. Image {r['image']}, "
             f"{r['frames']} random viewpoints per scene, best of {r['repeats']} passes (median pass in brackets).", "",
             "| scene | triangles | raycast | depth+labels | shaded | shaded+shadows | observation (style shading + noise) | observation after a turn |",
             "|---|---|---|---|---|---|---|---|"]
    for name, s in r["scenes"].items():
        cells = [f"{s['modes'][k]['fps_best']} fps ({s['modes'][k]['fps_median']})" if k in s["modes"] else "-"
                 for k in ("raycast", "depth+labels", "shaded", "shaded+shadows", "observation", "observation+turn")]
        lines.append(f"| {name} | {s['triangles']} | " + " | ".join(cells) + " |")
    base = r["scenes"].get("source-seed1")
    vd = [n for n in r["scenes"] if n.startswith("viewdep")]
    if base and vd:
        lines += ["", "The view-dependent family against `source` in the same run: the two-idle-core rate from CPU time "
                  "(and its ratio to `source`), then the wall-clock best pass on this shared machine (and its ratio):", "",
                  "| scene | shaded | observation | observation after a turn |", "|---|---|---|---|"]
        for n in vd:
            m, e, be = r["scenes"][n]["modes"], r["scenes"][n]["idle_estimate_fps"], base["idle_estimate_fps"]
            lines.append(f"| {n} | " + " | ".join(
                f"{e[k]} fps idle ({e[k] / be[k]:.2f}x); {m[k]['fps_best']} fps wall ({m[k]['fps_best'] / base['modes'][k]['fps_best']:.2f}x)"
                for k in ("shaded", "observation", "observation+turn")) + " |")
    lines += ["", "CPU time per frame (all threads) and the rate two otherwise idle cores would give (ray cast on both "
              "cores, numpy on one): the measure that does not depend on what else runs on a shared machine.", "",
              "| scene | raycast | depth+labels | shaded | observation |", "|---|---|---|---|---|"]
    for name, s in r["scenes"].items():
        e = s.get("idle_estimate_fps", {})
        cells = [f"{s['modes'][k]['cpu_ms']} ms CPU -> {e.get(k, '?')} fps" for k in ("raycast", "depth+labels", "shaded", "observation")]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    src = r["scenes"].get("source-seed1", {})
    if "numpy_baseline" in src:
        b = src["numpy_baseline"]
        sh = src["modes"]["shaded"]["fps_best"]
        lines += ["", f"Plain per-pixel numpy baseline (every ray against all {b['triangles']} triangles, Lambert shading), timed at "
                  f"{b['image']} and scaled to 320x240: {b['s_per_frame_320x240']} s/frame = {b['fps_320x240']} fps, "
                  f"i.e. the renderer is {sh / b['fps_320x240']:.0f}x faster; depth agrees with RaycastingScene to "
                  f"{b['max_depth_difference_m']:.1e} m."]
    if "scaling" in src:
        s = src["scaling"]
        lines += ["", "Triangle scaling (shaded, same 20 views, each level splits every triangle into four):", "",
                  "| triangles | ms/frame (best) | fps |", "|---|---|---|"]
        lines += [f"| {lv['triangles']} | {lv['ms_best']} | {lv['fps_best']} |" for lv in s["levels"]]
        lines += ["", f"{s['triangle_ratio']:.0f}x the triangles cost {s['time_ratio']}x the time: time ~ triangles^{s['exponent']} (sub-linear)."]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
