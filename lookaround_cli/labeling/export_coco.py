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

from pathlib import Path

from lookaround_cli.io.atomic import write_json_atomic
from lookaround_cli.labeling.export_split import SPLITS, ExportReport, split_frames, staged_export


def export_coco(dataset_root: Path | str, labels: dict, out: Path | str, val_fraction: float = 0.1,
                overwrite: bool = False) -> ExportReport:
    """Write a label file as a COCO dataset folder (one annotation file per split).

    An :class:`~lookaround_cli.labeling.export_split.Exporter`: its arguments and errors.
    """
    root, out = Path(dataset_root), Path(out)
    rep = ExportReport(out)
    with staged_export(out, overwrite, root, "coco") as tmp:
        frames = split_frames(labels, val_fraction)
        info = dict(labels.get("info", {}))
        info.pop("summary", None)
        info.pop("samples", None)
        for part in SPLITS:
            images, anns = [], []
            for fr in frames[part]:
                fr.place(root, tmp / "images" / part)
                images.append({**fr.image, "file_name": fr.name, "dataset_file_name": fr.image["file_name"]})
                for a in fr.annotations:
                    rep.ignored += int(bool(a.get("iscrowd")))
                    anns.append(a)
            (tmp / "images" / part).mkdir(parents=True, exist_ok=True)
            doc = {"info": {**info, "split": part, "image_root": f"images/{part}"}, "images": images,
                   "annotations": anns, "categories": labels["categories"]}
            write_json_atomic(tmp / "annotations" / f"instances_{part}.json", doc, indent=None)
            rep.images[part] = len(images)
            rep.objects[part] = sum(1 for a in anns if not a.get("iscrowd"))
    rep.files = [out / "annotations" / f"instances_{p}.json" for p in SPLITS]
    return rep
