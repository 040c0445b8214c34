"""One object from six viewpoints with the off-the-shelf detector's prediction on each (docs picture).

The object (by default the couch of the unseen ``viewdep-target`` scene 100) is seen from: the front
and a three-quarter side at a standing person's eye height (the views the detector was trained on),
then from the robot's camera (0.88 m): the side, behind, too close (truncated) and far away. Each
panel is titled with the viewpoint and the detector's class and score for the detection (score >= 0.5)
that best overlaps the object, if its mask IoU is 0.5 or more (the premise measurement's rule), else
"missed"; that detection is drawn red, the others (score >= 0.5) yellow.

Run: ``.venv/bin/python -m benchmarks.premise_views --seeds 104 [--category couch] [--out docs/img/viewdep_six_views.jpg]``
(the docs picture: the couch of ``viewdep-target`` scene 104; seeds 100-106 were searched for the object
with the most of the six views possible).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import cv2
import numpy as np

from benchmarks.common import ROOT
from lookaround_cli.sim.generator import generate_apartment
from lookaround_cli.sim.photo_views import ObjectSilhouette, front_angle_deg, look_at
from lookaround_cli.sim.simulator import SimConfig, Simulator

#: (title, angle to the front (deg), horizontal distance (m), camera height (m), photo camera?)
VIEWS = (("front, eye height", 0.0, 2.6, 1.6, True), ("three-quarter, eye height", 45.0, 2.6, 1.6, True),
         ("robot: side", 90.0, 2.2, 0.88, False), ("robot: behind", 180.0, 2.2, 0.88, False),
         ("robot: too close", 20.0, 1.0, 0.88, False), ("robot: far", 30.0, 5.0, 0.88, False))


def view_pose(scene, sim: Simulator, silhouette, inst, centre: np.ndarray, ang: float, dist: float, h: float,
              photo: bool) -> np.ndarray | None:
    """A camera pose near the requested one (angle to the front, distance, height) that sees the object.

    Candidates: distances within +-60 % and angles within +-20 degrees of the request, on free floor;
    the first (nearest to the request) where at least 30 % of the object's in-image silhouette is
    visible is taken.
    """
    f = inst.front()
    cands = [(abs(d - dist) / dist + abs(da) / 40.0, d, da) for d in np.linspace(0.4 * dist, 1.6 * dist, 13)
             for da in (0.0, -10.0, 10.0, -20.0, 20.0)]
    for _, d, da in sorted(cands):
        a = math.radians(ang + da)
        direction = np.array([math.cos(a) * f[0] - math.sin(a) * f[1], math.sin(a) * f[0] + math.cos(a) * f[1]])
        p = centre[:2] + d * direction
        if not scene.nav.is_free(p[None], 0.2)[0]:
            continue
        aim = centre.copy() if photo else np.array([centre[0], centre[1], h])  # the robot's camera looks level
        T = look_at(np.array([p[0], p[1], h]), aim)
        solo = silhouette.mask(inst.id, T, sim.intrinsics)
        if solo.sum() < 50:
            continue
        seen = sim.renderer.render(T, sim.intrinsics, shading=False).instance == inst.id
        if (seen & solo).sum() >= 0.3 * solo.sum():
            return T
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--style", default="viewdep-target")
    ap.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102],
                    help="scenes to look in: the object with the most feasible views is shown")
    ap.add_argument("--category", default="couch")
    ap.add_argument("--weights", default="data_samples/detector/compact_viewdep.pt")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "viewdep_six_views.jpg")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    from lookaround_cli.detection.config import InferenceConfig
    from lookaround_cli.detection.inference import Detector
    from lookaround_cli.viz.overlay import draw_overlay

    det = Detector.from_weights(ROOT / args.weights, config=InferenceConfig(batch_size=1, threads=1, device="cpu", score_thresh=0.3))
    best_plan = None
    for seed in args.seeds:
        scene = generate_apartment(seed, args.style)
        sims = {True: Simulator(scene, SimConfig(hfov_deg=65.0, seed=1)), False: Simulator(scene, SimConfig(seed=1))}
        sil = ObjectSilhouette(scene, sims[False].renderer)
        for inst in (i for i in scene.task_instances() if i.category == args.category and i.yaw is not None):
            tri = scene.triangles[scene.tri_instance == inst.id]
            v = scene.vertices[tri].reshape(-1, 3)
            centre = (v.min(0) + v.max(0)) / 2
            poses = [view_pose(scene, sims[photo], sil, inst, centre, ang, dist, h, photo) for _, ang, dist, h, photo in VIEWS]
            n = sum(p is not None for p in poses)
            if best_plan is None or n > best_plan[0]:
                best_plan = (n, seed, scene, sims, inst, centre, poses)
    if best_plan is None:
        raise SystemExit(f"no {args.category} in {args.style} scenes {args.seeds}")
    _, seed, scene, sims, inst, centre, poses = best_plan
    panels = []
    for (title, ang, dist, h, photo), T in zip(VIEWS, poses):
        sim = sims[photo]
        if T is None:
            img = np.zeros((sim.config.height, sim.config.width, 3), np.uint8)
            panels.append(_title(img, f"{title}: no such view in this scene"))
            continue
        obs = sim.render_at(T)
        dets = det([obs.rgb])[0]
        obj = obs.instance == inst.id
        best, iou_best = -1, 0.0
        for k in range(len(dets.labels)):  # the measurement's rule: score >= 0.5, mask IoU >= 0.5
            if dets.scores[k] < 0.5:
                continue
            inter = np.logical_and(dets.masks[k], obj).sum()
            iou = inter / max(np.logical_or(dets.masks[k], obj).sum(), 1)
            if iou > iou_best:
                best, iou_best = k, iou
        keep = dets.scores >= 0.5
        names = scene.classes
        colours = np.array([[230, 60, 60] if k == best else [250, 220, 60] for k in range(len(dets.labels))], np.uint8)
        texts = [f"{names[int(c) - 1]} {s:.2f}" for c, s in zip(dets.labels, dets.scores)]
        xywh = dets.boxes.copy()
        xywh[:, 2:] -= xywh[:, :2]
        img = draw_overlay(obs.rgb, dets.masks[keep], xywh[keep], colours[keep].reshape(-1, 3), [t for t, k in zip(texts, keep) if k]) \
            if keep.any() else obs.rgb
        dist_m = float(np.linalg.norm(T[:3, 3] - centre))
        fa = front_angle_deg(scene, inst.id, T[:2, 3], centre[:2])
        pred = f"{names[int(dets.labels[best]) - 1]} {dets.scores[best]:.2f}" if best >= 0 and iou_best >= 0.5 else "missed"
        panels.append(_title(img, f"{title} ({fa:.0f} deg, {dist_m:.1f} m): {pred}"))
    row1, row2 = np.concatenate(panels[:3], 1), np.concatenate(panels[3:], 1)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), cv2.cvtColor(np.concatenate([row1, row2], 0), cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 90])
    print(args.out, f"{inst.category} {inst.id} of {args.style} seed {seed}")


def _title(img: np.ndarray, text: str) -> np.ndarray:
    bar = np.full((20, img.shape[1], 3), 32, np.uint8)
    cv2.putText(bar, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (255, 255, 255), 1, cv2.LINE_AA)
    return np.concatenate([bar, img], 0)


if __name__ == "__main__":
    main()
