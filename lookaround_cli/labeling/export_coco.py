"""Pseudo-labels as a COCO dataset folder, the layout Detectron2 (``register_coco_instances``) and
MMDetection (``CocoDataset``) read.

Layout::

    OUT/images/{train,val}/NAME          the frames' colour images (hard links, else copies)
    OUT/annotations/instances_{train,val}.json
        COCO with ``file_name`` relative to ``images/{split}/``, RLE masks, ``bbox``, ``area``,
        ``iscrowd`` (ignore regions stay crowd annotations, which both frameworks leave out of
        the losses), and lookaround's extras (``instance_id``, ``class_probs``, ``score``)

Register with Detectron2: ``register_coco_instances("mine_train", {}, "OUT/annotations/instances_train.json", "OUT/images/train")``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.atomic import write_json_atomic
from lookaround_cli.labeling.export_split import (
    SPLITS,
    commit_dir,
    export_names,
    place_image,
    split_images,
    staging_dir,
)
from lookaround_cli.labeling.export_yolo import ExportReport


def export_coco(dataset_root: Path | str, labels: dict, out: Path | str, val_fraction: float = 0.1,
                overwrite: bool = False) -> ExportReport:
    """Write a label file as a COCO dataset folder (one annotation file per split).

    Args:
        dataset_root: the dataset the labels are for (``images[].file_name`` is relative to it).
        labels: the COCO label document (``lookaround label``'s output).
        out: the export folder.
        val_fraction: share of each episode's last frames that go to ``val``.
        overwrite: replace an existing export.

    Raises:
        InputError: an image file is missing; OutputExistsError: ``out`` exists.
    """
    root, out = Path(dataset_root), Path(out)
    tmp = staging_dir(out, overwrite, root, "coco")
    rep = ExportReport(out)
    try:
        by_image = coco_io.index_by_image(labels)
        split = split_images(labels["images"], val_fraction)
        flat = export_names(labels["images"])
        info = dict(labels.get("info", {}))
        info.pop("summary", None)
        info.pop("samples", None)
        for part in SPLITS:
            images, anns = [], []
            for im in split[part]:
                name = flat[int(im["id"])]
                place_image(root / str(im["file_name"]), tmp / "images" / part / name)
                images.append({**im, "file_name": name, "dataset_file_name": im["file_name"]})
                for a in by_image.get(int(im["id"]), []):
                    rep.ignored += int(bool(a.get("iscrowd")))
                    anns.append(a)
            (tmp / "images" / part).mkdir(parents=True, exist_ok=True)
            doc = {"info": {**info, "split": part, "image_root": f"images/{part}"}, "images": images,
                   "annotations": anns, "categories": labels["categories"]}
            write_json_atomic(tmp / "annotations" / f"instances_{part}.json", doc, indent=None)
            rep.images[part] = len(images)
            rep.objects[part] = sum(1 for a in anns if not a.get("iscrowd"))
        commit_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    rep.files = [out / "annotations" / f"instances_{p}.json" for p in SPLITS]
    return rep
