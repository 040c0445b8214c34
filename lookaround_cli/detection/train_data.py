"""Training data: COCO JSON labels (ground truth or pseudo-labels) over one or more datasets.

Each item is ``(image, target)`` in torchvision's detection format, with extra target keys
the Disagreement Reconciliation losses use:

- ``class_probs``: (M, K+1) float32 soft targets (the annotation's ``class_probs`` mapped to the
  task classes, or one-hot of its category when it has none);
- ``instance_ids``: (M,) int64 instance ids made unique across all sources (-1 when the label has
  no ``instance_id``);
- ``ignore_boxes``: (R, 4) float32 xyxy crowd annotations (``iscrowd: 1``, any category): regions
  that are neither object nor background (:mod:`lookaround_cli.detection.ignore`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lookaround_cli.detection.class_map import ClassMap
from lookaround_cli.detection.ignore import IGNORE_KEY
from lookaround_cli.errors import InputError
from lookaround_cli.io import coco as coco_io
from lookaround_cli.io.dataset import Dataset, read_rgb


@dataclass(frozen=True)
class LabelSource:
    """One dataset and the COCO JSON labels of (some of) its frames.

    Attributes:
        dataset: the dataset folder.
        labels: COCO JSON; None means the dataset's ``annotations/ground_truth.json``.
    """

    dataset: Path
    labels: Path | None = None

    def labels_path(self) -> Path:
        return Path(self.labels) if self.labels is not None else Dataset(self.dataset).annotation_path()

    @staticmethod
    def parse(spec: str) -> "LabelSource":
        """``DATASET`` or ``DATASET:LABELS.json`` (a relative LABELS path is relative to DATASET)."""
        if ":" in spec and not Path(spec).exists():
            ds, lab = spec.rsplit(":", 1)
            lab_p = Path(lab)
            # Relative to DATASET first (as documented); a path relative to the working directory
            # is accepted only when the dataset has no such file.
            if not lab_p.is_absolute() and ((Path(ds) / lab_p).exists() or not lab_p.exists()):
                lab_p = Path(ds) / lab_p
            return LabelSource(Path(ds), lab_p)
        return LabelSource(Path(spec), None)


@dataclass(frozen=True)
class AugmentConfig:
    """Training augmentation (colour jitter as in the paper's setup; flips are our addition).

    Attributes:
        brightness / contrast / saturation: jitter factors drawn uniformly in ``[1 - x, 1 + x]``.
        hue: hue shift drawn uniformly in ``[-x, x]`` (fraction of the colour wheel).
        hflip: probability of a horizontal flip.
        enabled: switch all augmentation off.
    """

    brightness: float = 0.3
    contrast: float = 0.3
    saturation: float = 0.3
    hue: float = 0.03
    hflip: float = 0.5
    enabled: bool = True


@dataclass
class _Item:
    source: int
    path: Path
    height: int
    width: int
    labels: np.ndarray  # (M,) int64 task labels
    boxes: np.ndarray  # (M, 4) float32 xyxy
    segs: list[Any]
    probs: np.ndarray  # (M, K+1) float32
    ids: np.ndarray  # (M,) int64 global ids (-1 unknown)
    ignore: np.ndarray  # (R, 4) float32 xyxy ignore regions (crowd annotations)


@dataclass
class LabelReport:
    """What was read, and what was dropped (and why)."""

    images: int = 0
    annotations: int = 0
    dropped_category: dict[str, int] = field(default_factory=dict)
    dropped_tiny: int = 0
    images_without_labels: int = 0
    images_skipped: int = 0
    with_class_probs: int = 0
    with_instance_id: int = 0
    instances: int = 0
    ignore_regions: int = 0

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _category_map(coco: dict, task_names: tuple[str, ...], where: str) -> tuple[dict[int, int], ClassMap]:
    cats = sorted(coco.get("categories", []), key=lambda c: int(c["id"]))
    if not cats:
        raise InputError(f"{where}: no categories")
    names = [str(c["name"]) for c in cats]
    cmap = ClassMap.from_names(names, task_names)
    return {int(c["id"]): int(cmap.index[i + 1]) for i, c in enumerate(cats)}, cmap


def check_labels_match(coco: dict, ds: Dataset, where: Path | str) -> None:
    """Check COCO labels against the dataset they are for, before any training starts.

    Besides the COCO structure (``io.coco.validate_coco``: unique image ids, annotations on listed
    images and categories), every image must name a file of the dataset with the size of that
    frame's camera, and a mask (RLE) must have its image's size.

    Args:
        coco: the labels (COCO dict).
        ds: the dataset.
        where: the labels file, for messages.

    Raises:
        InputError: naming the labels file, the image or annotation and what is wrong.
    """
    coco_io.validate_coco(coco, str(where))
    by_file = {r.rgb: ds.cameras[r.camera] for r in ds.records}
    sizes: dict[int, tuple[int, int]] = {}
    for im in coco["images"]:
        try:
            iid, fn, w, h = int(im["id"]), str(im["file_name"]), int(im["width"]), int(im["height"])
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{where}: image entry {im!r:.80} lacks id, file_name, width or height") from None
        sizes[iid] = (w, h)
        cam = by_file.get(fn)
        if cam is None:
            if not (ds.root / fn).is_file():
                raise InputError(f"{where}: image {fn!r} (id {iid}) is not a frame of the dataset {ds.root}: "
                                 "labels made for another dataset? relabel this one (`lookaround label`)")
            continue
        if (cam.width, cam.height) != (w, h):
            raise InputError(f"{where}: image {fn!r} (id {iid}) is {cam.width}x{cam.height} in the dataset {ds.root}, "
                             f"the labels say {w}x{h}: labels made for another image size; relabel this dataset "
                             "(`lookaround label`)")
    for a in coco["annotations"]:
        seg = a.get("segmentation")
        w, h = sizes[int(a["image_id"])]
        if isinstance(seg, dict) and "size" in seg and [int(v) for v in seg["size"]] != [h, w]:
            raise InputError(f"{where}: annotation {a.get('id')} has a mask of {seg['size'][1]}x{seg['size'][0]} on image "
                             f"id {a['image_id']} of {w}x{h}: labels made for another image size")


class LabelledFrames(torch.utils.data.Dataset):
    """Images and labels of several :class:`LabelSource`, in the task class space.

    Args:
        sources: datasets with their COCO labels.
        class_names: the task classes (label order 1..K).
        augment: augmentation settings (None: none).
        seed: base seed; augmentation of item ``i`` in epoch ``e`` depends only on (seed, e, i).
        min_box_px: boxes narrower or lower than this (px) are dropped.
        skip_unlabelled: leave out the images without a (kept) label.

    Raises:
        InputError: unreadable labels, images that do not exist, no usable category.
    """

    def __init__(self, sources: list[LabelSource], class_names: tuple[str, ...], augment: AugmentConfig | None = None,
                 seed: int = 0, min_box_px: float = 1.0, skip_unlabelled: bool = False) -> None:
        self.sources = list(sources)
        self.class_names = tuple(class_names)
        self.augment = augment
        self.seed = int(seed)
        self.epoch = 0
        self.report = LabelReport()
        self.items: list[_Item] = []
        gid: dict[tuple[int, int], int] = {}
        k1 = len(self.class_names) + 1
        for si, src in enumerate(self.sources):
            ds = Dataset(src.dataset)
            lp = src.labels_path()
            if not lp.is_file():
                raise InputError(f"{lp}: labels not found (pass DATASET:LABELS.json)")
            coco = coco_io.read_json(lp, "labels file")
            cat_to_task, cmap = _category_map(coco, self.class_names, str(lp))
            cat_names = {int(c["id"]): c["name"] for c in coco["categories"]}
            by_image: dict[int, list[dict]] = {}
            for a in coco.get("annotations", []):
                by_image.setdefault(int(a["image_id"]), []).append(a)
            check_labels_match(coco, ds, lp)
            for im in coco.get("images", []):
                path = ds.root / im["file_name"]
                if not path.is_file():
                    raise InputError(f"{lp}: image {im['file_name']!r} not found under {ds.root}")
                h, w = int(im["height"]), int(im["width"])
                labels, boxes, segs, probs, ids, ignore = [], [], [], [], [], []
                for a in by_image.get(int(im["id"]), []):
                    if a.get("iscrowd", 0):
                        # a crowd region is neither object nor background (of any class)
                        x, y, bw, bh = (float(v) for v in a["bbox"])
                        x0, y0, x1, y1 = max(0.0, x), max(0.0, y), min(float(w), x + bw), min(float(h), y + bh)
                        if x1 > x0 and y1 > y0:
                            ignore.append((x0, y0, x1, y1))
                        continue
                    k = cat_to_task.get(int(a["category_id"]), -1)
                    if k <= 0:
                        nm = cat_names.get(int(a["category_id"]), str(a["category_id"]))
                        self.report.dropped_category[nm] = self.report.dropped_category.get(nm, 0) + 1
                        continue
                    x, y, bw, bh = (float(v) for v in a["bbox"])
                    x0, y0, x1, y1 = max(0.0, x), max(0.0, y), min(float(w), x + bw), min(float(h), y + bh)
                    if x1 - x0 < min_box_px or y1 - y0 < min_box_px:
                        self.report.dropped_tiny += 1
                        continue
                    if "class_probs" in a:
                        cp = np.asarray(a["class_probs"], np.float64)[None]
                        if cp.shape[1] != len(cmap.source_names) + 1:
                            raise InputError(f"{lp}: annotation {a.get('id')} has {cp.shape[1]} class_probs, "
                                             f"expected {len(cmap.source_names) + 1} (background + categories)")
                        q = cmap.map_probs(cp)[0]
                        self.report.with_class_probs += 1
                    else:
                        q = np.zeros(k1, np.float32)
                        q[k] = 1.0
                    iid = a.get("instance_id")
                    if iid is not None:
                        key = (si, int(iid))
                        if key not in gid:
                            gid[key] = len(gid)
                        ids.append(gid[key])
                        self.report.with_instance_id += 1
                    else:
                        ids.append(-1)
                    labels.append(k)
                    boxes.append((x0, y0, x1, y1))
                    segs.append(a.get("segmentation"))
                    probs.append(q)
                self.report.images += 1
                self.report.annotations += len(labels)
                self.report.ignore_regions += len(ignore)
                if not labels:
                    self.report.images_without_labels += 1
                    if skip_unlabelled:
                        self.report.images_skipped += 1
                        continue
                self.items.append(_Item(si, path, h, w, np.asarray(labels, np.int64),
                                        np.asarray(boxes, np.float32).reshape(-1, 4), segs,
                                        np.asarray(probs, np.float32).reshape(-1, k1), np.asarray(ids, np.int64),
                                        np.asarray(ignore, np.float32).reshape(-1, 4)))
        self.report.instances = len(gid)
        if not self.items:
            raise InputError("no labelled images in " + ", ".join(str(s.labels_path()) for s in self.sources))

    def __len__(self) -> int:
        return len(self.items)

    def set_epoch(self, epoch: int) -> None:
        """Select the augmentation draws of ``epoch``."""
        self.epoch = int(epoch)

    def instances(self) -> list[frozenset[int]]:
        """Global instance ids labelled in each item (for the batch sampler)."""
        return [frozenset(int(i) for i in it.ids if i >= 0) for it in self.items]

    def __getitem__(self, i: int) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        it = self.items[i]
        rgb = read_rgb(it.path)
        if rgb.shape[:2] != (it.height, it.width):
            raise InputError(f"{it.path}: image is {rgb.shape[1]}x{rgb.shape[0]}, labels say {it.width}x{it.height}")
        masks = _masks(it)
        img = torch.from_numpy(rgb).permute(2, 0, 1).float().div_(255.0)
        boxes = torch.from_numpy(it.boxes.copy())
        ignore = torch.from_numpy(it.ignore.copy())
        m = torch.from_numpy(masks.astype(np.uint8))
        if self.augment is not None and self.augment.enabled:
            rng = np.random.default_rng([self.seed, self.epoch, i])
            img = _colour_jitter(img, self.augment, rng)
            if rng.random() < self.augment.hflip:
                img = img.flip(-1)
                m = m.flip(-1)
                w = float(it.width)
                boxes = torch.stack([w - boxes[:, 2], boxes[:, 1], w - boxes[:, 0], boxes[:, 3]], dim=1)
                ignore = torch.stack([w - ignore[:, 2], ignore[:, 1], w - ignore[:, 0], ignore[:, 3]], dim=1)
        target = {
            "boxes": boxes, "labels": torch.from_numpy(it.labels.copy()), "masks": m,
            "class_probs": torch.from_numpy(it.probs.copy()), "instance_ids": torch.from_numpy(it.ids.copy()),
            "image_index": torch.tensor(i), IGNORE_KEY: ignore,
        }
        return img, target


def _masks(it: _Item) -> np.ndarray:
    """(M, H, W) bool masks of an item; a label without segmentation gets its filled box."""
    out = np.zeros((len(it.labels), it.height, it.width), bool)
    for j, seg in enumerate(it.segs):
        if seg is None or (isinstance(seg, list) and not seg):
            x0, y0, x1, y1 = it.boxes[j]
            out[j, int(np.floor(y0)):int(np.ceil(y1)), int(np.floor(x0)):int(np.ceil(x1))] = True
        else:
            m = coco_io.segmentation_to_mask(seg, it.height, it.width)
            if m.shape != (it.height, it.width):
                raise InputError(f"{it.path}: a mask is {m.shape[1]}x{m.shape[0]}, the image {it.width}x{it.height}")
            out[j] = m
    return out


def _colour_jitter(img: torch.Tensor, cfg: AugmentConfig, rng: np.random.Generator) -> torch.Tensor:
    """Brightness, contrast, saturation and hue jitter in a random order (torchvision ColorJitter semantics)."""
    from torchvision.transforms.v2 import functional as TF

    ops = []
    if cfg.brightness > 0:
        f = float(rng.uniform(1 - cfg.brightness, 1 + cfg.brightness))
        ops.append(lambda x, f=f: TF.adjust_brightness(x, f))
    if cfg.contrast > 0:
        f = float(rng.uniform(1 - cfg.contrast, 1 + cfg.contrast))
        ops.append(lambda x, f=f: TF.adjust_contrast(x, f))
    if cfg.saturation > 0:
        f = float(rng.uniform(1 - cfg.saturation, 1 + cfg.saturation))
        ops.append(lambda x, f=f: TF.adjust_saturation(x, f))
    if cfg.hue > 0:
        f = float(rng.uniform(-cfg.hue, cfg.hue))
        ops.append(lambda x, f=f: TF.adjust_hue(x, f))
    for j in rng.permutation(len(ops)):
        img = ops[j](img)
    return img.clamp_(0.0, 1.0)


def collate(batch: list[tuple[torch.Tensor, dict[str, torch.Tensor]]]) -> tuple[list[torch.Tensor], list[dict[str, torch.Tensor]]]:
    """List-of-images / list-of-targets collation for detection models."""
    return [b[0] for b in batch], [b[1] for b in batch]
