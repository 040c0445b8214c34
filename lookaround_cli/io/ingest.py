"""``lookaround ingest``: any supported input -> canonical dataset (orchestration only).

The per-format work lives in ``log_ingest`` (bags, MCAP) and ``folder`` (TUM and posed
RGB-D folders); this module detects the format, opens the output atomically, attaches ground
truth recorded beside a log, records the resolved configuration, and runs the optional pose check.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from lookaround_cli import __version__
from lookaround_cli.config_file import to_jsonable
from lookaround_cli.errors import InputError
from lookaround_cli.io.dataset import DatasetWriter
from lookaround_cli.io.formats import FOLDER_FORMATS, detect_formats, open_log
from lookaround_cli.io.log_ingest import LogIngestConfig, ingest_log
from lookaround_cli.io.topic_select import TopicOverrides, choose_topics

GT_SIDE_FILES = ("ground_truth.json", "lookaround_gt.json")


@dataclass
class IngestRequest:
    """Everything one ingest needs.

    Attributes:
        sources: input paths (several only for ROS bags, which are merged).
        out: output dataset folder.
        fmt: input format, or None to detect it.
        overrides: topic choices.
        log: log options.
        folder: folder options (``folder.FolderOptions``) for TUM / posed folders.
        overwrite: replace an existing output.
        first_frame, last_frame: folder frame index range (``last_frame`` exclusive).
    """

    sources: list[Path]
    out: Path
    fmt: str | None = None
    overrides: TopicOverrides = field(default_factory=TopicOverrides)
    log: LogIngestConfig = field(default_factory=LogIngestConfig)
    folder: Any = None
    overwrite: bool = False
    first_frame: int = 0
    last_frame: int | None = None


@dataclass
class IngestResult:
    """What ingest produced: the dataset path, its statistics, and notes on the choices made."""

    out: Path
    fmt: str
    stats: dict
    notes: list[str]
    ground_truth: Path | None = None


def find_ground_truth(sources: list[Path]) -> Path | None:
    """A ground-truth COCO side file recorded with the log (by ``lookaround sim record``), if any.

    Looked for inside a bag directory (``ground_truth.json``) or beside a bag file
    (``NAME.gt.json``).
    """
    for src in sources:
        cands = [src / n for n in GT_SIDE_FILES] if src.is_dir() else [src.with_suffix(".gt.json")] + [src.parent / n for n in GT_SIDE_FILES]
        for c in cands:
            if c.is_file():
                return c
    return None


def attach_ground_truth(gt_path: Path, writer: DatasetWriter, frames: list[tuple[int, int, str]]) -> dict:
    """Rewrite a stamp-keyed COCO file for the written frames.

    Args:
        gt_path: COCO JSON whose ``images[]`` carry ``stamp_ns`` (the colour header stamp).
        writer: the open dataset writer.
        frames: ``(index, stamp_ns, rgb_rel_path)`` of the written frames.

    Returns:
        Counts: images matched, annotations kept.
    """
    try:
        coco = json.loads(gt_path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise InputError(f"{gt_path}: cannot read ground truth ({e})") from None
    by_stamp = {int(im["stamp_ns"]): im for im in coco.get("images", []) if "stamp_ns" in im}
    if coco.get("images") and not by_stamp:
        raise InputError(f"{gt_path}: images[] have no stamp_ns; cannot match them to frames")
    old_to_new: dict[Any, int] = {}
    images = []
    for idx, stamp, rel in frames:
        im = by_stamp.get(int(stamp))
        if im is None:
            continue
        old_to_new[im["id"]] = idx
        images.append({**im, "id": idx, "file_name": rel})
    anns: list[dict[str, Any]] = []
    for a in coco.get("annotations", []):
        if a["image_id"] in old_to_new:
            anns.append({**a, "id": len(anns) + 1, "image_id": old_to_new[a["image_id"]]})
    out = {k: v for k, v in coco.items() if k not in ("images", "annotations")}
    out.update(images=images, annotations=anns)
    writer.write_annotations("ground_truth", out)
    return {"images": len(images), "annotations": len(anns)}


def run_ingest(req: IngestRequest, progress: Callable[[int, int], None] | None = None) -> IngestResult:
    """Ingest ``req.sources`` into ``req.out``.

    Raises:
        InputError: for every problem with the input (see the readers), or when the output
            exists without ``overwrite``.
    """
    from lookaround_cli.io.output_dir import check_not_input, prepare_output_dir

    opts_files = [getattr(req.folder, k, None) for k in ("intrinsics_file",)] if req.folder is not None else []
    check_not_input(req.out, [*req.sources, *opts_files])
    prepare_output_dir(req.out, req.overwrite, ("dataset",))  # before reading anything
    fmt = req.fmt or detect_formats(req.sources)
    if fmt == "dataset":
        raise InputError(f"{req.sources[0]}: already a lookaround dataset; nothing to ingest (use `lookaround info`)")
    episode = req.log.episode or req.sources[0].resolve().name.removesuffix(".bag").removesuffix(".mcap")
    source_meta: dict[str, Any] = {"format": fmt, "files": [str(p) for p in req.sources], "tool": f"lookaround {__version__}"}
    with DatasetWriter(req.out, overwrite=req.overwrite, rgb_format=req.log.rgb_format,
                       jpeg_quality=req.log.jpeg_quality, source=source_meta) as writer:
        if fmt in FOLDER_FORMATS:
            from lookaround_cli.io.folder import FolderOptions, ingest_folder

            opts = req.folder or FolderOptions()
            if fmt == "tum" and opts.layout == "auto":
                opts.layout = "tum"
            stats_obj = ingest_folder(req.sources[0], writer, opts, episode=episode, stride=req.log.stride,
                                      start=req.first_frame, end=req.last_frame, max_frames=req.log.max_frames,
                                      progress=progress)
            stats = stats_obj.to_dict()
            notes: list[str] = [f"{'posed RGB-D' if fmt == 'folder' else fmt} folder {req.sources[0]}"]
            writer.source.update(pose_source="pose file", options=to_jsonable(opts))
            gt = None
        else:
            with open_log(req.sources, fmt) as reader:
                topics = reader.topics()
                choice = choose_topics(topics, req.overrides, source=", ".join(map(str, req.sources)))
                s = ingest_log(reader, topics, choice, writer, req.log, episode, progress)
                writer.source.update(reader=reader.description, rgb_topic=choice.rgb, depth_topic=choice.depth,
                                   info_topic=choice.info, pose_source=choice.pose_source, world_frame=s.world_frame,
                                   camera_frame=s.camera_frame, undistorted=s.undistorted)
                stats, notes = s.to_dict(), choice.notes
            gt = find_ground_truth(req.sources)
            if gt is not None:
                frames = [(i, d["stamp_ns"], d["rgb"]) for i, d in enumerate(writer.iter_written())]
                stats["ground_truth"] = attach_ground_truth(gt, writer, frames)
                notes.append(f"ground truth attached from {gt}")
        writer.source["config"] = to_jsonable(req.log)
        writer.extra_meta["ingest"] = {"stats": stats, "notes": notes}
    return IngestResult(req.out, fmt, stats, notes, ground_truth=(req.out / "annotations" / "ground_truth.json") if gt else None)

