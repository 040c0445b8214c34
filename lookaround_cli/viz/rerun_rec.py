"""Optional rerun (``.rrd``) recording of a labelling run: frames, pseudo-labels and the map on a timeline.

Needs the ``rerun-sdk`` package (``pip install rerun-sdk``, the ``viz`` extra); :func:`require_rerun` says so
clearly when it is missing. Open the file with ``rerun FILE.rrd``.

Entities: ``world`` (z up); ``world/camera`` (the frame's pose) with ``world/camera/image``
(pinhole, OpenCV axes) holding ``rgb``, ``labels`` (segmentation by class, with the class names
as annotation context) and ``boxes`` (pseudo-label boxes, captioned class and instance id);
``world/map/{EPISODE}`` the instances' voxel centres coloured by class (static).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.viz.colors import class_colors

INSTALL_HINT = "pip install rerun-sdk (the 'viz' extra of lookaround)"


def rerun_available() -> bool:
    """Whether ``rerun-sdk`` can be imported."""
    try:
        import rerun  # noqa: F401
    except Exception:
        return False
    return True


def require_rerun() -> None:
    """Raise a one-line :class:`InputError` when ``rerun-sdk`` is not installed."""
    if not rerun_available():
        raise InputError(f"`rerun=True` needs the optional rerun-sdk package, which is not installed: {INSTALL_HINT}")


def _entity(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name) or "_"


class RerunRecorder:
    """Write a ``.rrd`` recording (to a temporary file renamed into place by :meth:`close`).

    Args:
        path: the ``.rrd`` file.
        classes: task class names (label order 1..K).
        application_id: rerun application id.
    """

    def __init__(self, path: Path | str, classes: tuple[str, ...] | list[str], application_id: str = "lookaround") -> None:
        require_rerun()
        import rerun as rr

        self.rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        self.rec = rr.RecordingStream(application_id)
        self.rec.save(str(self.tmp))
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        cols = class_colors(np.arange(len(classes) + 1))
        ctx = [(0, "background", (0, 0, 0))] + [(k + 1, str(n), tuple(int(c) for c in cols[k + 1])) for k, n in enumerate(classes)]
        self.rec.log("world", rr.AnnotationContext(ctx), static=True)
        self.classes = tuple(classes)

    def log_frame(self, index: int, stamp_ns: int, intr: Intrinsics, T_world_cam: np.ndarray, rgb_path: Path | None,
                  class_image: np.ndarray, boxes_xywh: np.ndarray, box_classes: np.ndarray, box_texts: list[str]) -> None:
        """One frame: pose, camera, colour image, pseudo-label segmentation and boxes.

        Args:
            index: frame index (the ``frame`` timeline).
            stamp_ns: frame stamp (the ``time`` timeline, seconds).
            intr: intrinsics.
            T_world_cam: (4, 4) camera-to-world transform.
            rgb_path: the encoded colour image file (logged as is), or None.
            class_image: (H, W) class of each pixel's pseudo-label (0 = none).
            boxes_xywh: (N, 4) pseudo-label boxes.
            box_classes: (N,) their classes.
            box_texts: N captions.
        """
        rr = self.rr
        self.rec.set_time("frame", sequence=int(index))
        self.rec.set_time("time", duration=float(stamp_ns) * 1e-9)
        T = np.asarray(T_world_cam, np.float64)
        self.rec.log("world/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        self.rec.log("world/camera/image", rr.Pinhole(image_from_camera=intr.K, resolution=[intr.width, intr.height]))
        if rgb_path is not None:
            self.rec.log("world/camera/image/rgb", rr.EncodedImage(path=str(rgb_path)))
        self.rec.log("world/camera/image/labels", rr.SegmentationImage(np.asarray(class_image, np.uint16)))
        self.rec.log("world/camera/image/boxes", rr.Boxes2D(array=np.asarray(boxes_xywh, np.float32).reshape(-1, 4),
                                                            array_format=rr.Box2DFormat.XYWH,
                                                            class_ids=np.asarray(box_classes, np.uint16), labels=box_texts))

    def log_map(self, episode: str, centres: np.ndarray, classes: np.ndarray, voxel_size: float) -> None:
        """The instance voxels of one map (static)."""
        rr = self.rr
        self.rec.log(f"world/map/{_entity(episode)}", rr.Points3D(np.asarray(centres, np.float32), class_ids=np.asarray(classes, np.uint16),
                                                                  radii=float(voxel_size) / 2), static=True)

    def close(self) -> Path:
        """Finish the file and move it into place."""
        self.rec.flush()
        try:
            self.rec.disconnect()
        except Exception:  # pragma: no cover - older SDKs
            pass
        os.replace(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial recording."""
        try:
            self.rec.disconnect()
        except Exception:  # pragma: no cover
            pass
        self.tmp.unlink(missing_ok=True)
