"""What the label exports share: the train/val split of a label file's images and placing the image files.

The split keeps views of one place together: the last ``val_fraction`` of each episode's frames
(in frame order) go to ``val``, the rest to ``train``. A random split of a recording would put
near-identical neighbouring frames on both sides, and the validation figures would flatter.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from lookaround_cli.errors import InputError

SPLITS = ("train", "val")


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
