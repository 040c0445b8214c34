"""Which way is up in a world frame the input did not promise to be z-up (posed RGB-D folders).

The toolkit's world is gravity-aligned with z up (DESIGN.md). Logs (REP-103) and the simulator are;
folder datasets keep their pose file's world ("as given"), often y-up (OpenGL, ICL-NUIM) or y-down.
A robot's or a hand-held camera's image rows point roughly along gravity: the mean over frames of
the camera's y axis (OpenCV optical frame: y down) in world coordinates is the down direction.
Yaw cancels out of the mean; a constant pitch shrinks it but does not turn it.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from lookaround_cli.errors import InputError

#: Mean camera-y vectors shorter than this do not say which way is down (cameras rolled every way).
MIN_AGREEMENT = 0.5
#: An estimate this close (degrees) to a world axis is snapped to it (worlds are axis-aligned in practice).
SNAP_DEG = 30.0


@dataclass(frozen=True)
class UpAxis:
    """The world's up direction and the rotation that makes it +z.

    Attributes:
        up: (3,) unit vector, world coordinates.
        name: ``"+z"``, ``"-y"``... for an axis, ``"estimated"`` otherwise.
        agreement: length of the mean camera-y vector (1 = every camera upright and level).
        R_zup_world: (3, 3) rotation taking world coordinates to a z-up frame (identity for +z).
    """

    up: np.ndarray
    name: str
    agreement: float
    R_zup_world: np.ndarray

    @property
    def is_z_up(self) -> bool:
        return self.name == "+z"


def _rotation_to_z(up: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``up`` to +z (Rodrigues)."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(up, z)
    c = float(np.dot(up, z))
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * (1.0 / (1.0 + c))


def estimate_up_axis(T_world_cam: np.ndarray, where: str = "dataset") -> UpAxis:
    """Estimate the world's up direction from camera poses.

    Args:
        T_world_cam: (N, 4, 4) camera-to-world poses (OpenCV optical camera frame).
        where: the dataset, for messages.

    Returns:
        The up axis (snapped to a world axis within :data:`SNAP_DEG`).

    Raises:
        InputError: no poses, or cameras whose y axes do not agree on a down direction.
    """
    T = np.asarray(T_world_cam, np.float64).reshape(-1, 4, 4)
    if len(T) == 0:
        raise InputError(f"{where}: no poses to tell which way is up")
    mean_down = T[:, :3, 1].mean(axis=0)
    agreement = float(np.linalg.norm(mean_down))
    if agreement < MIN_AGREEMENT:
        raise InputError(f"{where}: the world frame is not known to be z-up and the cameras' image rows do not agree on "
                         f"a down direction (agreement {agreement:.2f} < {MIN_AGREEMENT}); are the poses OpenGL-style or "
                         "world-to-camera (`lookaround ingest --pose-convention gl` / `--invert-poses`)? Else convert "
                         "them to a z-up world, or use `lookaround label --method self-training` (no map)")
    up = -mean_down / agreement
    axis = int(np.argmax(np.abs(up)))
    if np.degrees(np.arccos(min(1.0, abs(float(up[axis]))))) <= SNAP_DEG:
        sign = 1.0 if up[axis] > 0 else -1.0
        up = np.zeros(3)
        up[axis] = sign
        name = f"{'+' if sign > 0 else '-'}{'xyz'[axis]}"
    else:
        name = "estimated"
    return UpAxis(up, name, agreement, _rotation_to_z(up))


def world_is_z_up(meta: dict) -> bool:
    """Whether a dataset's metadata promises a z-up world (every source but an "as given" folder)."""
    src = meta.get("source") or {}
    if not isinstance(src, dict):
        return True
    ups = [src.get("world_up")] + [i.get("world_up") for i in src.get("inputs") or [] if isinstance(i, dict)]
    return all(u is None or u == "z" for u in ups)


def z_up_view(ds: Any) -> tuple[Any, str | None]:
    """A dataset whose poses are in a z-up world: ``ds`` itself, or an in-memory copy with rotated poses.

    A folder dataset keeps its pose file's world ("as given"); the voxel map's floor, the top-down
    and occupancy maps assume z up. Its up axis is estimated from the cameras and the poses of a
    copy rotated (``T' = R_zup_world @ T``; files are not touched). Per-image outputs (labels) do
    not change with the world frame. Datasets whose metadata promise a z-up world are returned as
    they are.

    Args:
        ds: a :class:`lookaround_cli.io.dataset.Dataset`.

    Returns:
        ``(dataset, note)``: the note says what was done (None when nothing was).

    Raises:
        InputError: the up direction cannot be told from the poses.
    """
    if world_is_z_up(ds.meta):
        return ds, None
    up = estimate_up_axis(ds.poses(), f"{ds.root}")
    if up.is_z_up:
        return ds, None
    A = np.eye(4)
    A[:3, :3] = up.R_zup_world
    view = copy.copy(ds)
    view.records = [dataclasses.replace(r, T_world_cam=A @ r.T_world_cam) for r in ds.records]
    if isinstance(ds.meta.get("floor_z"), (int, float)):  # a height along the old z means nothing now
        view.meta = {k: v for k, v in ds.meta.items() if k != "floor_z"}
    return view, (f"world up: the poses' world is not z-up (source world_up 'as given'); up is world {up.name} "
                  f"(from the cameras' image rows, agreement {up.agreement:.2f}), so the map, floor and top-down "
                  "pictures use a world rotated to z up")
