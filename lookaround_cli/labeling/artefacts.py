"""What ``lookaround label`` writes to look at: per-map files (voxel map, PLYs, top-down and
occupancy PNGs, ``instances.json``), side-by-side sample pictures and the optional rerun recording."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from lookaround_cli.core.detections import FrameDetections
from lookaround_cli.detection.sources import DetectionSource
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.atomic import write_json_atomic
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.labeling.config import LabelConfig
from lookaround_cli.labeling.projection import FrameProjection
from lookaround_cli.mapping.disagreement import topdown_disagreement
from lookaround_cli.mapping.instances import Instances
from lookaround_cli.mapping.voxel_map import SemanticVoxelMap


def safe_name(name: str) -> str:
    """``name`` as a folder name (characters other than letters, digits, ``-_.`` become ``_``)."""
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name) or "_"


def sample_frames(n: int, k: int) -> set[int]:
    """Up to ``k`` evenly spaced indices of ``range(n)``."""
    if k <= 0 or n == 0:
        return set()
    return {int(i) for i in np.unique(np.round(np.linspace(0, n - 1, min(k, n))).astype(int))}


def occupancy_grid(ds: Dataset, frames: list[int], floor_z: float) -> Any:
    """An empty explored/obstacle grid centred on the group's first camera (None if unavailable)."""
    try:
        from lookaround_cli.mapping.occupancy import OccupancyGrid
    except Exception:  # pragma: no cover - occupancy is an optional artefact
        return None
    xy = ds.records[frames[0]].T_world_cam[:2, 3]
    return OccupancyGrid(center=(float(xy[0]), float(xy[1])), floor_z=float(floor_z if np.isfinite(floor_z) else 0.0))


def map_artefacts(gdir: Path, ds: Dataset, name: str, frames: list[int], vmap: SemanticVoxelMap, inst: Instances,
                  ent: np.ndarray, ids: np.ndarray, classes: tuple[str, ...], cfg: LabelConfig, occ: Any,
                  support: np.ndarray | None) -> dict[str, str]:
    """Write one map group's files into ``gdir``.

    Args:
        gdir: the group's folder (created).
        ds: the dataset.
        name: the group's name.
        frames: its frame indices (the trajectory drawn on the top-down maps).
        vmap: its voxel map.
        inst: its (kept) instances.
        ent: (U,) their disagreement (nats).
        ids: (U,) their dataset-wide ids.
        classes: task class names.
        cfg: the labelling configuration (top-down cell size).
        occ: the group's occupancy grid, or None.
        support: (U,) view support of the instances, or None.

    Returns:
        Artefact name -> file.
    """
    from lookaround_cli.viz.maps import export_voxel_plys, save_occupancy_png, save_topdown_png

    out: dict[str, str] = {}
    gdir.mkdir(parents=True, exist_ok=True)
    vmap.save(gdir / "voxel_map.npz")
    out["voxel_map"] = str(gdir / "voxel_map.npz")
    if len(vmap):
        for k, p in export_voxel_plys(vmap, inst, ent, gdir, ids).items():
            out[f"ply_{k}"] = str(p)
    traj = np.stack([ds.records[i].T_world_cam[:2, 3] for i in frames])
    td = topdown_disagreement(inst, ent, cell=cfg.map.topdown_cell)
    out["topdown_disagreement"] = str(save_topdown_png(
        td.values, td.origin, td.cell, gdir / "disagreement_topdown.png",
        f"top-down disagreement, {name} (total {td.total():.1f})", "sum of instance entropies (nats)",
        trajectory_xy=traj))
    if occ is not None:
        out["occupancy"] = str(save_occupancy_png(occ.explored, occ.obstacle, occ.origin, occ.cell_m, gdir / "occupancy.png",
                                                  f"explored / obstacles from depth, {name}", trajectory_xy=traj))
    rows = []
    for u in range(len(inst)):
        rows.append({"instance_id": int(ids[u]), "class": classes[int(inst.classes[u]) - 1], "category_id": int(inst.classes[u]),
                     "disagreement": float(ent[u]), "class_probs": [float(x) for x in inst.mean_probs[u]],
                     "observations": int(inst.obs_count[u]), "voxels": int(inst.voxel_count[u]),
                     "centroid": [float(x) for x in inst.centroid[u]], "aabb_min": [float(x) for x in inst.aabb_min[u]],
                     "aabb_max": [float(x) for x in inst.aabb_max[u]],
                     "view_support": None if support is None else float(support[u])})
    write_json_atomic(gdir / "instances.json", {"group": name, "voxel_size": inst.voxel_size, "instances": rows})
    out["instances"] = str(gdir / "instances.json")
    return out


def label_samples(source: DetectionSource, annotations: list[dict], n_lab: np.ndarray, k: int,
                  threshold: float) -> tuple[dict[int, FrameDetections], dict[int, list[dict]]]:
    """The frames the sample pictures show: up to ``k`` frames *with* labels, spread over the run
    (evenly spaced frames of the whole run often had none), with the detector's view of each.

    Returns:
        ``(raw, labels)``: per chosen frame index, its detections above ``threshold`` and its
        labels (ignore regions left out).
    """
    labelled = np.flatnonzero(n_lab > 0)
    pool = labelled if labelled.size else np.arange(len(n_lab))
    chosen = sorted({int(pool[j]) for j in sample_frames(len(pool), k)})
    labs: dict[int, list[dict]] = {i: [] for i in chosen}
    for a in annotations:
        i = int(a["image_id"]) - 1
        if i in labs and not a.get("iscrowd"):
            labs[i].append(a)
    raw: dict[int, FrameDetections] = {}
    for i in chosen:
        dets = source.get(i)
        raw[i] = dets.select(dets.scores >= threshold)
    return raw, labs


def sample_pictures(art_dir: Path, ds: Dataset, raw: dict[int, FrameDetections], labs: dict[int, list[dict]],
                    classes: tuple[str, ...], method: str) -> list[Path]:
    """Side-by-side PNGs (detector | labels) of the frames of ``labs`` under ``art_dir/samples/``."""
    from lookaround_cli.viz.overlay import save_png, side_by_side

    paths = []
    for i in sorted(labs):
        anns = labs[i]
        intr = ds.intrinsics(i)
        rgb = ds.load_rgb(i)
        masks = coco_io.rles_to_masks([a["segmentation"] for a in anns], intr.height, intr.width)
        boxes = np.array([a["bbox"] for a in anns], np.float64).reshape(-1, 4)
        cls = np.array([a["category_id"] for a in anns], np.int64)
        texts = [f"{classes[a['category_id'] - 1]} #{a['instance_id']} {a['score']:.2f}" for a in anns]
        img = side_by_side(rgb, raw.get(i, FrameDetections.empty(intr.height, intr.width, len(classes))), masks, boxes, cls,
                           texts, classes, "detector", method)
        paths.append(save_png(art_dir / "samples" / f"frame_{i:06d}.png", img))
    return paths


def record_frame(recorder: Any, ds: Dataset, i: int, anns: list[dict], classes: tuple[str, ...],
                 proj: FrameProjection | None = None) -> None:
    """Log frame ``i`` and its labels to a :class:`lookaround_cli.viz.rerun_rec.RerunRecorder`."""
    intr = ds.intrinsics(i)
    rec = ds.records[i]
    cls_img = np.zeros((intr.height, intr.width), np.uint16)
    if proj is not None and proj.labels is not None and len(proj) and len(anns) == len(proj):
        # Map labels (instance rows) to classes through the annotations' order (= proj.ids order;
        # with labels demoted to ignore regions by min_label_score the orders differ: masks below).
        lut = np.zeros(int(proj.ids.max()) + 2, np.uint16)
        lut[proj.ids + 1] = [a["category_id"] for a in anns]
        cls_img = lut[proj.labels + 1]
    else:
        for a in anns:
            cls_img[coco_io.rle_to_mask(a["segmentation"])] = a["category_id"]
    boxes = np.array([a["bbox"] for a in anns], np.float64).reshape(-1, 4)
    texts = [f"{classes[a['category_id'] - 1]} #{a['instance_id']}" for a in anns]
    recorder.log_frame(i, rec.stamp_ns, intr, rec.T_world_cam, ds.root / rec.rgb, cls_img, boxes,
                       np.array([a["category_id"] for a in anns], np.int64), texts)
