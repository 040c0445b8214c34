"""Pictures of the semantic map: voxel PLYs and top-down PNGs (disagreement, occupancy)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lookaround_cli.mapping.instances import Instances
from lookaround_cli.mapping.voxel_map import SemanticVoxelMap
from lookaround_cli.viz.colors import CLASS_PALETTE, class_colors, instance_colors, scalar_colors
from lookaround_cli.viz.figure_png import save_figure_png
from lookaround_cli.viz.ply import write_point_ply


def export_voxel_plys(vmap: SemanticVoxelMap, instances: Instances, disagreement: np.ndarray, out_dir: Path | str,
                      instance_ids: np.ndarray | None = None) -> dict[str, Path]:
    """Write the voxel map three times, as voxel-centre point clouds.

    - ``voxels_class.ply``: every voxel, coloured by its class (background grey); properties
      ``class`` and ``count`` (observations).
    - ``voxels_instance.ply``: the instances' voxels, coloured by instance; properties
      ``instance`` (dataset-wide id) and ``class``.
    - ``voxels_disagreement.ply``: the instances' voxels coloured by their instance's
      disagreement (entropy, nats; viridis from 0 to log(K+1)); property ``entropy``.

    Args:
        vmap: the map.
        instances: its instances.
        disagreement: (U,) entropy of each instance (nats).
        out_dir: folder.
        instance_ids: (U,) dataset-wide ids (default: 0..U-1).

    Returns:
        name -> path of the files written.
    """
    out_dir = Path(out_dir)
    v = vmap.voxels()
    cls = vmap.voxel_classes()
    paths = {"class": write_point_ply(out_dir / "voxels_class.ply", v.centres, class_colors(cls),
                                      {"class": cls, "count": v.counts})}
    ids = instances.ids if instance_ids is None else np.asarray(instance_ids)
    per_voxel = instances.voxel_instance()
    centres = instances.voxel_centres()
    paths["instance"] = write_point_ply(out_dir / "voxels_instance.ply", centres, instance_colors(ids[per_voxel]),
                                        {"instance": ids[per_voxel], "class": instances.classes[per_voxel]})
    ent = np.asarray(disagreement, np.float64)[per_voxel]
    paths["disagreement"] = write_point_ply(out_dir / "voxels_disagreement.ply", centres,
                                            scalar_colors(ent, 0.0, float(np.log(vmap.num_channels))), {"entropy": ent})
    return paths


def save_topdown_png(values: np.ndarray, origin: np.ndarray, cell: float, path: Path | str, title: str,
                     colorbar_label: str, cmap: str = "magma", trajectory_xy: np.ndarray | None = None,
                     vmax: float | None = None) -> Path:
    """A top-down scalar map (world x right, y up) with a colour bar.

    Args:
        values: (ny, nx) map; row index grows with world y.
        origin: (2,) world (x, y) of the lower corner of cell [0, 0] (m).
        cell: cell edge (m).
        path: output PNG.
        title: figure title.
        colorbar_label: what the colour bar measures (with units).
        cmap: matplotlib colormap.
        trajectory_xy: optional (T, 2) camera positions drawn as a line.
        vmax: top of the colour scale (default: the maximum).
    """
    from matplotlib.figure import Figure

    ny, nx = values.shape if values.size else (1, 1)
    vals = values if values.size else np.zeros((1, 1))
    x0, y0 = float(origin[0]), float(origin[1])
    extent = (x0, x0 + nx * cell, y0, y0 + ny * cell)
    fig = Figure(figsize=(6.4, 5.4))
    ax = fig.add_subplot(1, 1, 1)
    masked = np.ma.masked_where(vals <= 0, vals)
    im = ax.imshow(masked, origin="lower", extent=extent, cmap=cmap, vmin=0.0,
                   vmax=vmax if vmax is not None else (float(vals.max()) if vals.max() > 0 else 1.0), interpolation="nearest")
    ax.set_facecolor("#dddddd")
    if trajectory_xy is not None and len(trajectory_xy):
        t = np.asarray(trajectory_xy)
        ax.plot(t[:, 0], t[:, 1], "-", color="#1f77b4", lw=1, label="camera")
        ax.plot(t[:1, 0], t[:1, 1], "o", color="#1f77b4", ms=4)
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    fig.colorbar(im, ax=ax, label=colorbar_label, shrink=0.85)
    return save_figure_png(fig, path)


def save_occupancy_png(explored: np.ndarray, obstacle: np.ndarray, origin: np.ndarray, cell: float, path: Path | str,
                       title: str, trajectory_xy: np.ndarray | None = None) -> Path:
    """The top-down explored/obstacle map with a legend (unknown grey, free white, obstacle black).

    Args:
        explored: (ny, nx) bool explored cells (row index grows with world y).
        obstacle: (ny, nx) bool obstacle cells.
        origin: (2,) world (x, y) of the lower corner of cell [0, 0] (m).
        cell: cell edge (m).
        path: output PNG.
        title: figure title.
        trajectory_xy: optional (T, 2) camera positions.
    """
    from matplotlib.figure import Figure
    from matplotlib.artist import Artist
    from matplotlib.patches import Patch

    img = np.full(explored.shape + (3,), 0.6)
    img[explored] = 1.0
    img[explored & obstacle] = 0.0
    ny, nx = explored.shape
    x0, y0 = float(origin[0]), float(origin[1])
    # Crop to the explored part (the grid has generous margins).
    if explored.any():
        rows, cols = np.flatnonzero(explored.any(axis=1)), np.flatnonzero(explored.any(axis=0))
        r0, r1 = max(rows[0] - 5, 0), min(rows[-1] + 6, ny)
        c0, c1 = max(cols[0] - 5, 0), min(cols[-1] + 6, nx)
        img = img[r0:r1, c0:c1]
        x0, y0 = x0 + c0 * cell, y0 + r0 * cell
        ny, nx = r1 - r0, c1 - c0
    fig = Figure(figsize=(6.4, 5.4))
    ax = fig.add_subplot(1, 1, 1)
    ax.imshow(img, origin="lower", extent=(x0, x0 + nx * cell, y0, y0 + ny * cell), interpolation="nearest")
    handles: list[Artist] = [Patch(facecolor=(0.6,) * 3, label="unknown"), Patch(facecolor="white", edgecolor="k", label="free"),
               Patch(facecolor="black", label="obstacle")]
    if trajectory_xy is not None and len(trajectory_xy):
        t = np.asarray(trajectory_xy)
        (line,) = ax.plot(t[:, 0], t[:, 1], "-", color="#d62728", lw=1, label="camera")
        handles.append(line)
    ax.legend(handles=handles, loc="upper right", fontsize=8)
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    return save_figure_png(fig, path)


def class_legend(classes: tuple[str, ...] | list[str]) -> list[tuple[str, tuple[int, int, int]]]:
    """(name, RGB) of each task class, for legends."""
    rgb = [class_colors(np.array([k + 1]))[0] for k in range(len(classes))]
    return [(n, (int(c[0]), int(c[1]), int(c[2]))) for n, c in zip(classes, rgb)]


__all__ = ["CLASS_PALETTE", "class_legend", "export_voxel_plys", "save_occupancy_png", "save_topdown_png"]
