"""Pictures of rendered frames for people: depth colour maps, instance maps, contact sheets."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from lookaround_cli.sim.simulator import Observation, Simulator
from lookaround_cli.sim.topdown import CLASS_COLORS


def depth_picture(depth: np.ndarray, max_m: float = 6.0) -> np.ndarray:
    """(H, W, 3) uint8 RGB colour map of (H, W) depth in metres (invalid = black)."""
    d = np.clip(np.asarray(depth, np.float32) / max_m, 0, 1)
    img = cv2.applyColorMap((255 - d * 255).astype(np.uint8), cv2.COLORMAP_TURBO)[:, :, ::-1].copy()
    img[~(depth > 0)] = 0
    return img


def instance_picture(instance: np.ndarray, class_id: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB: a random-looking colour per instance id; task-class pixels outlined in their class colour."""
    ids = np.asarray(instance, np.int64)
    h = (ids * 2654435761) & 0xFFFFFF
    img = np.stack([(h >> 16) & 255, (h >> 8) & 255, h & 255], -1).astype(np.uint8)
    img = (img // 2 + 40).astype(np.uint8)
    img[ids == 0] = 0
    if class_id is not None:
        for c in np.unique(class_id):
            if c == 0 or c >= len(CLASS_COLORS):
                continue
            m = (class_id == c).astype(np.uint8)
            img[m > 0] = CLASS_COLORS[c]
            edge = m - cv2.erode(m, np.ones((3, 3), np.uint8))
            img[edge > 0] = 255
    return img


def contact_sheet(obs: list[Observation], max_depth_m: float = 6.0) -> np.ndarray:
    """Rows of (RGB | depth | instances) for each observation."""
    rows = [np.concatenate([o.rgb, depth_picture(o.depth, max_depth_m), instance_picture(o.instance, o.class_id)], 1) for o in obs]
    return np.concatenate(rows, 0)


def write_frame_pictures(sim: Simulator, states: list, out: Path | str, prefix: str = "frame") -> list[Path]:
    """Render states and write ``{prefix}_NN_{rgb,depth,instances}.png`` plus a contact sheet."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files, obs = [], []
    for k, st in enumerate(states):
        o = sim.render_at(sim.camera_pose(st), sim.stamp_ns(k), k)
        obs.append(o)
        assert o.rgb is not None  # pictures come from a shading renderer
        for name, img in (("rgb", o.rgb), ("depth", depth_picture(o.depth)), ("instances", instance_picture(o.instance, o.class_id))):
            p = out / f"{prefix}_{k:02d}_{name}.png"
            cv2.imwrite(str(p), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            files.append(p)
    sheet = out / f"{prefix}_sheet.png"
    cv2.imwrite(str(sheet), cv2.cvtColor(contact_sheet(obs), cv2.COLOR_RGB2BGR))
    files.append(sheet)
    return files
