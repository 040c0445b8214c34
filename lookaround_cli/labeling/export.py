"""``label --export``: a label file in the layouts trainers read (one entry per format)."""

from __future__ import annotations

from pathlib import Path

from lookaround_cli.errors import InputError
from lookaround_cli.io import coco as coco_io
from lookaround_cli.labeling.export_coco import export_coco
from lookaround_cli.labeling.export_split import Exporter, ExportReport
from lookaround_cli.labeling.export_yolo import export_yolo

#: format name -> its writer
EXPORTERS: dict[str, Exporter] = {"yolo": export_yolo, "coco": export_coco}


def default_export_dir(labels_path: Path, fmt: str) -> Path:
    """``DATASET/exports/STEM-FMT`` for ``DATASET/labels/STEM.json``, else ``STEM-FMT`` beside the labels."""
    labels_path = Path(labels_path)
    base = labels_path.parent.parent / "exports" if labels_path.parent.name == "labels" else labels_path.parent
    return base / f"{labels_path.stem}-{fmt}"


def export_labels(dataset_root: Path | str, labels_path: Path | str, fmt: str, out: Path | str | None = None,
                  val_fraction: float = 0.1, overwrite: bool = False) -> ExportReport:
    """Export the labels ``labels_path`` of a dataset as ``fmt`` (``yolo`` or ``coco``) into ``out``.

    Raises:
        InputError: unknown format or unreadable labels; OutputExistsError: ``out`` exists.
    """
    if fmt not in EXPORTERS:
        raise InputError(f"export format {fmt!r}: choose one of {', '.join(EXPORTERS)}")
    labels = coco_io.load_coco(labels_path)
    target = Path(out) if out is not None else default_export_dir(Path(labels_path), fmt)
    return EXPORTERS[fmt](dataset_root, labels, target, val_fraction, overwrite)
