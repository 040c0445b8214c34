"""Code shared by the benchmark scripts (``python -m benchmarks.NAME`` from the repository root).

- paths: the repository root, ``benchmarks/results/``, the scratch folder ``benchmarks/_work/`` and the
  third-party recordings in ``../shared/data/``;
- the real-recording input and the plain per-point baseline of the voxel-map and label benchmarks
  (``bench_voxel_map``, ``bench_label``);
- opening a finished Table I run and fine-tuning + scoring some of its cells again with other
  settings (``table1_finetune_noise``, ``table1_finetune_sweep``, ``table1_label_oracle``,
  ``table1_label_coverage``).

Benchmarks import from here and from ``lookaround_cli``, never from each other.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.mapping.config import MapConfig
from lookaround_cli.mapping.noise import BoxScene, look_at
from lookaround_cli.mapping.voxel_map import mask_points, world_points

if TYPE_CHECKING:
    import torch

    from lookaround_cli.bench.table1 import Table1Run

#: the repository root
ROOT = Path(__file__).resolve().parents[1]
#: where results are committed (JSON + Markdown summaries, pictures)
RESULTS = ROOT / "benchmarks" / "results"
#: scratch space for generated inputs (git-ignored)
WORK = ROOT / "benchmarks" / "_work"
#: the third-party recordings (see its README); benchmarks fall back to synthetic input without it
SHARED_DATA = ROOT.parent / "shared" / "data"

# ------------------------------------------------------------------ voxel map / label benchmarks
#: classes of the synthetic detections (the paper's six)
K = 6
#: the real recording the voxel-map and label benchmarks read (real depth and poses)
DATA = SHARED_DATA / "open3d_livingroom"


def load_frames(n: int) -> tuple[str, list[tuple[np.ndarray, Intrinsics, np.ndarray]]]:
    """(source, [(depth 640x480, intrinsics, T_world_cam)])."""
    log = DATA / "test_scene" / "trajectory.log"
    if log.is_file():
        poses = np.array(log.read_text().split(), float).reshape(-1, 19)[:, 3:].reshape(-1, 4, 4)
        intr = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
        out = []
        for i in range(min(n, len(poses))):
            raw = cv2.imread(str(DATA / "depth" / f"{i:05d}.png"), cv2.IMREAD_UNCHANGED)
            out.append((raw.astype(np.float32) / 1000.0, intr, poses[i]))
        return "open3d_livingroom", out
    scene = BoxScene(np.array([[1.0, 0.5, 0], [-1.6, 0.4, 0], [-0.5, -1.7, 0]]) + 0.013,
                     np.array([[1.8, 1.2, 0.5], [-0.9, 1.4, 0.8], [0.4, -1.2, 1.0]]) + 0.013, [1, 2, 3])
    intr = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
    out = []
    for a in np.linspace(0, 2 * np.pi, n, endpoint=False):
        T = look_at([3 * np.cos(a), 3 * np.sin(a), 1.4], [0, 0, 0.4])
        out.append((scene.render(intr, T)[0], intr, T))
    return "synthetic boxes", out


def downsample(depth: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, Intrinsics]:
    """Half-size depth (nearest neighbour) and the matching intrinsics."""
    small = cv2.resize(depth, (intr.width // 2, intr.height // 2), interpolation=cv2.INTER_NEAREST)
    return small, intr.scaled(0.5, 0.5)


class DictMap:
    """Straightforward per-point accumulation into a dict (same semantics as SemanticVoxelMap)."""

    def __init__(self, config: MapConfig) -> None:
        self.config = config
        self.vox: dict[tuple[int, int, int], list] = {}

    def add_frame(self, depth, intr, T, dets) -> None:
        pix, det, z = mask_points(depth, intr, dets, self.config)
        pts = world_points(pix, z, intr, T)
        vs = self.config.voxel_size
        seen = set()
        for p, n in zip(pts.tolist(), det.tolist()):
            key = (math.floor(p[0] / vs), math.floor(p[1] / vs),
                   math.floor(p[2] / vs))
            if (key, n) in seen:  # one observation per detection per voxel
                continue
            seen.add((key, n))
            e = self.vox.get(key)
            probs = dets.class_probs[n]
            if e is None:
                self.vox[key] = [probs.astype(np.float64), 1, probs.copy()]
            else:
                e[0] += probs
                e[1] += 1
                np.maximum(e[2], probs, out=e[2])


# ------------------------------------------------------------------ detector benchmarks
def timed_step(model: Any, state: dict, opt: "torch.optim.Optimizer", imgs: Any, tg: Any, seed: int) -> float:
    """Seconds of one training step (forward, backward, ``opt`` step) from the weights ``state``
    (``bench_detector``, ``bench_distill``)."""
    import torch

    model.load_state_dict(state)
    torch.manual_seed(seed)
    t0 = time.perf_counter()
    losses = model(imgs, tg)
    sum(losses.values()).backward()
    opt.step()
    opt.zero_grad(set_to_none=True)
    return time.perf_counter() - t0


# ------------------------------------------------------------------ Table I reruns
def rerun_parser(doc: str) -> argparse.ArgumentParser:
    """The arguments every rerun script takes: ``--config``, ``--run``, ``--cells``, ``--jobs``."""
    ap = argparse.ArgumentParser(description=doc.split("\n")[0])
    ap.add_argument("--config", type=Path, required=True, help="the table1 config the run was made with")
    ap.add_argument("--run", type=Path, required=True, help="a finished table1 output folder")
    ap.add_argument("--cells", nargs="+", required=True, help='"ROW/COLUMN" (first-seed data and labels)')
    ap.add_argument("--jobs", type=int, default=2)
    return ap


def table_cell(doc: dict[str, Any], row: str, column: str, seed: int) -> dict[str, Any] | None:
    """The cell ``row / column / seed`` of a ``table1.json`` document (None when the table has none)."""
    return next((c for c in doc["cells"] if c["row"] == row and c["column"] == column and c["seed"] == seed), None)


def open_run(config: Path, run_dir: Path) -> "Table1Run":
    """The finished run in ``run_dir``; exits when it was made with another config."""
    from lookaround_cli.bench.config import load_table1_config
    from lookaround_cli.bench.table1 import Table1Run, same_run

    run = Table1Run(load_table1_config(config), run_dir)
    if not same_run(json.loads((run_dir / "config.json").read_text()), run.config_doc(), labels=False):
        raise SystemExit(f"error: {run_dir} was not made with {config}")
    return run


def rerun_cells(run: "Table1Run", cells: list[str], variants: list[tuple[str, dict[str, Any]]], test_sets: list[Path],
                out_dir: Path, tag: str, jobs: int, seed: int | None = None,
                labels: dict[tuple[str, str], dict[str, str]] | None = None) -> list[tuple[str, str, dict[str, Any]]]:
    """Fine-tune and score each cell of one seed once per variant (done ones are read back).

    Args:
        cells: ``"ROW/COLUMN"`` specs.
        variants: ``(name, finetune overrides)``; ``name`` names the folder ``out_dir/ROW/COLUMN/NAME``.
        tag: prefix of the test sets' prediction-cache names, one per (cell, variant), so that two
            reruns scored at once never share one.
        seed: the table seed whose frames and labels are used (default: the first).
        labels: ``(cell spec, variant name) -> {dataset folder: label file}``: label files that
            replace the cell's own for that variant (the others keep theirs).

    Returns:
        ``(cell spec, variant name, run_cell result)`` in cell-major order.
    """
    from lookaround_cli.bench.table1 import Cell, run_cell, slug

    first = run.cfg.seeds[0] if seed is None else seed
    args, keys = [], []
    for spec in cells:
        row, column = spec.split("/")
        for name, overrides in variants:
            a = run.cell_args(Cell(row, column, first), test_sets)
            a["finetune"] = {**a["finetune"], **overrides}
            swap = (labels or {}).get((spec, name), {})
            a["sources"] = [[d, swap.get(d, lab)] for d, lab in a["sources"]]
            a["out"] = str(out_dir / slug(row) / slug(column) / name)
            a["eval_name"] = f"{tag}-{slug(row)}-{slug(column)}-s{first}-{slug(name)}"
            args.append(a)
            keys.append((spec, name))
    with ProcessPoolExecutor(jobs) as ex:
        results = list(ex.map(run_cell, args))
    return [(spec, name, r) for (spec, name), r in zip(keys, results)]
