"""What the label exports share: their interface and report, the train/val split of a label file's
images, staging the export folder and placing the image files.

The split keeps views of one place together: the last ``val_fraction`` of each episode's frames
(in frame order) go to ``val``, the rest to ``train``. A random split of a recording would put
near-identical neighbouring frames on both sides, and the validation figures would flatter.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from lookaround_cli.errors import InputError
from lookaround_cli.io import coco as coco_io

SPLITS = ("train", "val")


@dataclass
class ExportReport:
    """What an export wrote.

    Attributes:
        out: the export folder.
        images: images per split.
        objects: labels written per split.
        ignored: ignore regions left out (YOLO) or kept as crowd annotations (COCO).
        empty_masks: labels without a usable mask, left out.
        files: main files written (dataset YAML, annotation JSONs).
    """

    out: Path
    images: dict[str, int] = field(default_factory=dict)
    objects: dict[str, int] = field(default_factory=dict)
    ignored: int = 0
    empty_masks: int = 0
    files: list[Path] = field(default_factory=list)


class Exporter(Protocol):
    """A label export format's writer (one entry of :data:`lookaround_cli.labeling.export.EXPORTERS`)."""

    def __call__(self, dataset_root: Path | str, labels: dict, out: Path | str, val_fraction: float = 0.1,
                 overwrite: bool = False) -> ExportReport:
        """Write a label file as a dataset folder in the format's layout.

        Args:
            dataset_root: the dataset the labels are for (``images[].file_name`` is relative to it).
            labels: the COCO label document (``lookaround label``'s output).
            out: the export folder.
            val_fraction: share of each episode's last frames that go to ``val``.
            overwrite: replace an existing export.

        Raises:
            InputError: an image file is missing; OutputExistsError: ``out`` exists.
        """
        ...


def split_images(images: list[dict], val_fraction: float) -> dict[str, list[dict]]:
    """Split a COCO ``images`` list into ``train`` and ``val``.

    Args:
        images: COCO images (``episode`` and ``frame_index`` used when present, else one episode in id order).
        val_fraction: share of each episode's frames, from its end, that go to ``val`` (0: none).

    Returns:
        ``{"train": [...], "val": [...]}``.
    """
    if not 0 <= val_fraction < 1:
        raise InputError(f"export val_fraction must be in [0, 1), got {val_fraction}")
    episodes: dict[str, list[dict]] = {}
    for im in images:
        episodes.setdefault(str(im.get("episode", "")), []).append(im)
    out: dict[str, list[dict]] = {"train": [], "val": []}
    for ims in episodes.values():
        ims = sorted(ims, key=lambda im: (int(im.get("frame_index", im["id"])), int(im["id"])))
        n_val = round(val_fraction * len(ims))
        if val_fraction > 0 and len(ims) > 1:
            n_val = max(1, n_val)
        cut = len(ims) - n_val
        out["train"].extend(ims[:cut])
        out["val"].extend(ims[cut:])
    return out


def export_names(images: list[dict]) -> dict[int, str]:
    """A unique flat file name per image id (the colour file's name; its folders joined by ``_`` where names collide)."""
    plain = [Path(str(im["file_name"])).name for im in images]
    clash = {n for n in plain if plain.count(n) > 1}
    out: dict[int, str] = {}
    for im, name in zip(images, plain):
        out[int(im["id"])] = str(im["file_name"]).replace("/", "_").replace("\\", "_") if name in clash else name
    return out


@dataclass
class ExportFrame:
    """One image of an export split.

    Attributes:
        image: its entry in the label file's ``images``.
        name: its file name in the export (:func:`export_names`).
        annotations: its annotations in the label file.
    """

    image: dict
    name: str
    annotations: list[dict]

    def place(self, dataset_root: Path, images_dir: Path) -> None:
        """Put the image file (``dataset_root / file_name``) at ``images_dir / name`` (:func:`place_image`)."""
        place_image(dataset_root / str(self.image["file_name"]), images_dir / self.name)


def split_frames(labels: dict, val_fraction: float) -> dict[str, list[ExportFrame]]:
    """The images of a label file split into ``train`` and ``val`` (:func:`split_images`), with
    their export names and annotations.

    Args:
        labels: the COCO label document.
        val_fraction: share of each episode's last frames that go to ``val``.

    Returns:
        split name -> its frames, in :func:`split_images`'s order.
    """
    by_image = coco_io.index_by_image(labels)
    split = split_images(labels["images"], val_fraction)
    flat = export_names(labels["images"])
    return {part: [ExportFrame(im, flat[int(im["id"])], by_image.get(int(im["id"]), [])) for im in split[part]]
            for part in SPLITS}


#: the file that marks a folder as a lookaround label export (what ``--overwrite`` may replace)
EXPORT_MARKER = "lookaround_export.json"
EXPORT_FORMAT = "lookaround-export"


def staging_dir(out: Path, overwrite: bool, dataset_root: Path, kind: str) -> Path:
    """A fresh temporary folder beside ``out`` to write the export into (see :func:`commit_dir`).

    The output-folder rule of every command applies (:func:`lookaround_cli.io.output_dir.prepare_output_dir`):
    the export may lie inside the dataset but never over its own files, and ``--overwrite`` replaces
    only an earlier export (marked by :data:`EXPORT_MARKER`, written here first).

    Args:
        out: the export folder.
        overwrite: the user passed ``--overwrite``.
        dataset_root: the dataset the labels are for (an input).
        kind: ``yolo`` or ``coco``, recorded in the marker.

    Raises:
        OutputExistsError: ``out`` exists and is not empty, and either ``overwrite`` is false or it
            is not an earlier export.
        InputError: ``out`` is, contains or overlaps the dataset's own files.
    """
    from lookaround_cli import __version__
    from lookaround_cli.io.atomic import write_json_atomic
    from lookaround_cli.io.output_dir import prepare_output_dir

    prepare_output_dir(out, overwrite, ("export",), what="`export_dir`", inputs=(dataset_root,),
                       inside_ok=(dataset_root,))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)  # mkdtemp makes 0700 folders; give the export a plain folder's permissions
    write_json_atomic(tmp / EXPORT_MARKER, {"format": EXPORT_FORMAT, "kind": kind, "tool": f"lookaround {__version__}"})
    return tmp


@contextmanager
def staged_export(out: Path, overwrite: bool, dataset_root: Path, kind: str) -> Iterator[Path]:
    """The export's staging folder, committed to ``out`` when the block ends, removed when it raises.

    The arguments and errors are those of :func:`staging_dir`.
    """
    tmp = staging_dir(out, overwrite, dataset_root, kind)
    try:
        yield tmp
        commit_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def commit_dir(tmp: Path, out: Path) -> None:
    """Put the finished export in place: an interrupted export never leaves a folder that looks complete."""
    if out.exists():
        if out.is_dir():
            shutil.rmtree(out)
        else:
            out.unlink()
    os.replace(tmp, out)


def place_image(src: Path, dst: Path) -> None:
    """Hard-link ``src`` to ``dst`` (no extra space), copying when linking is impossible (other file system)."""
    if not src.is_file():
        raise InputError(f"{src}: image file missing (the labels name it)")
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)
