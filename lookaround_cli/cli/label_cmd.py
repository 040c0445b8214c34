"""``lookaround label``: argument handling only (the work is in ``lookaround_cli.labeling``)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from lookaround_cli.cli.app import app
from lookaround_cli.cli.progress import console
from lookaround_cli.errors import InputError
from lookaround_cli.labeling.methods.registry import DEFAULT_METHOD, method_names


@app.command(no_args_is_help=True)
def label(
    dataset: Path = typer.Argument(..., help="The dataset folder."),
    detections: Optional[str] = typer.Option(None, "--detections", "-d",
                                   help="Detection cache name under DATASET/detections/, or 'gt' (ground-truth masks) "
                                        "or 'gt-noisy[:SEED]' (with view-dependent class noise). Required unless --export-only."),
    method: str = typer.Option(DEFAULT_METHOD, "--method", "-m", help=f"{' | '.join(method_names())}."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output COCO JSON (default DATASET/labels/METHOD.json; "
                                                               "a relative path is relative to the working directory)."),
    config: Optional[Path] = typer.Option(None, "--config", help=r"TOML/JSON with \[label] and \[map] tables (LabelConfig and MapConfig fields)."),
    artefacts: Optional[Path] = typer.Option(None, "--artefacts", help="Folder for PLY/PNG/map files (default DATASET/maps/OUT_STEM)."),
    no_artefacts: bool = typer.Option(False, "--no-artefacts", help="Write only the labels and their summary."),
    rerun: bool = typer.Option(False, "--rerun", help=r"Also write a rerun recording (needs rerun-sdk: pip install 'lookaround\[viz]')."),
    merge_codetected: Optional[bool] = typer.Option(
        None, "--merge-codetected/--no-merge-codetected",
        help="Merge touching instances covered by the same detections (our addition; default off = the paper's same-class components)."),
    min_view_support: Optional[float] = typer.Option(
        None, "--min-view-support", min=0.0, max=1.0,
        help="Drop 3D instances that a detection overlaps in fewer than this share of the frames they project into "
             "(our addition; default 0.3; 0 keeps every instance, as the paper)."),
    min_label_score: Optional[float] = typer.Option(
        None, "--min-label-score", min=0.0, max=1.0,
        help="Write the map instances whose consistent probability of their class is below this as ignore regions "
             "instead of labels (our addition; default: keep all, as the paper)."),
    ignore_from: Optional[float] = typer.Option(
        None, "--ignore-from", min=0.0, max=1.0,
        help="Write the unlabelled detections scoring from this up to the method's threshold as ignore regions "
             "(crowd boxes fine-tuning trains neither as object nor as background; our addition; default 0.1)."),
    no_ignore: bool = typer.Option(False, "--no-ignore", help="Write no ignore regions (the paper's labels)."),
    classes: Optional[str] = typer.Option(None, "--classes", help="Task classes (names, comma-separated, or a file); must be the detections' classes; for gt sources, the ground-truth classes to label."),
    export: Optional[str] = typer.Option(None, "--export", help="Also write the labels as a training set: yolo (Ultralytics YOLO-seg folder + data.yaml) or coco (images + annotations/instances_{train,val}.json)."),
    export_dir: Optional[Path] = typer.Option(None, "--export-dir", help="Export folder (default DATASET/exports/OUT_STEM-FORMAT)."),
    val_fraction: float = typer.Option(0.1, "--val-fraction", min=0.0, max=0.99, help="Export: share of each episode's last frames that go to val (0: none)."),
    export_only: bool = typer.Option(False, "--export-only", help="Export the existing labels (--out or the default) without labelling again."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output."),
) -> None:
    """Turn detections into 3D-consistent pseudo-labels (COCO JSON) through the semantic voxel map."""
    from lookaround_cli.cli.progress import progress_bar
    from lookaround_cli.config_override import override
    from lookaround_cli.io.dataset import Dataset
    from lookaround_cli.labeling.config import load_label_config
    from lookaround_cli.labeling.pipeline import run_label

    ds = Dataset(dataset)
    if export_only:
        _export(ds.root, out.resolve() if out is not None else ds.root / "labels" / f"{method}.json", export, export_dir,
                val_fraction, overwrite)
        return
    if detections is None:
        raise InputError("--detections NAME is required (a detection cache, gt or gt-noisy), unless --export-only")
    if export is not None:
        from lookaround_cli.labeling.export import EXPORTERS

        if export not in EXPORTERS:
            raise InputError(f"--export {export}: choose one of {', '.join(EXPORTERS)}")
    cfg = load_label_config(config)
    changes: dict = {"method": method}
    if classes is not None:
        from lookaround_cli.classes import parse_class_list

        changes["classes"] = list(parse_class_list(classes) or ()) or None
    if no_artefacts:
        changes["artefacts"] = False
    if merge_codetected is not None:
        changes["merge_codetected"] = merge_codetected
    if min_view_support is not None:
        changes["min_view_support"] = min_view_support
    if min_label_score is not None:
        changes["min_label_score"] = min_label_score
    if ignore_from is not None and no_ignore:
        raise InputError("--ignore-from and --no-ignore: give one of them")
    if ignore_from is not None:
        changes["ignore_score_threshold"] = ignore_from
    if no_ignore:
        changes["ignore_score_threshold"] = None
    cfg = override(cfg, changes, "options")
    # A path the user types is relative to the working directory; the default lives in the dataset.
    out_path = out.resolve() if out is not None else ds.root / "labels" / f"{cfg.method}.json"
    from lookaround_cli.io.output_dir import check_not_input

    ds_inputs = [ds.root / n for n in ("dataset.json", "frames.jsonl", "rgb", "depth", "annotations", "detections")]
    check_not_input(out_path, [*ds_inputs, config], "--out")
    if artefacts is not None:
        check_not_input(artefacts, [ds.root, *ds_inputs, out_path, config], "--artefacts", inside_ok=[ds.root])
    with progress_bar("label", unit="frames") as update:
        stage: dict[str, str | None] = {"name": None}

        def progress(name: str, done: int, total: int) -> None:
            stage["name"] = name
            update(done, total)

        res = run_label(ds, detections, out_path, cfg, overwrite=overwrite, artefacts_dir=artefacts, rerun=rerun,
                        progress=progress)
    for t in res.summary.tables():
        console.print(t)
    for n in res.summary.notes:
        console.print(f"[yellow]note:[/] {n}", highlight=False, soft_wrap=True)
    console.print(f"wrote {res.out} ({res.summary.labels} labels), summary {res.summary_path}")
    if res.artefacts_dir is not None:
        console.print(f"artefacts in {res.artefacts_dir}")
    if export is not None:
        _export(ds.root, res.out, export, export_dir, val_fraction, overwrite)


def _export(ds_root: Path, labels: Path, fmt: Optional[str], out: Optional[Path], val_fraction: float, overwrite: bool) -> None:
    """``--export``: write the label file ``labels`` in a trainer's layout and say what was written."""
    from lookaround_cli.labeling.export import export_labels

    if fmt is None:
        raise InputError("--export-only needs --export yolo|coco")
    rep = export_labels(ds_root, labels, fmt, out.resolve() if out is not None else None, val_fraction, overwrite)
    parts = ", ".join(f"{k} {rep.images[k]} images / {rep.objects[k]} objects" for k in rep.images)
    extra = f"; {rep.ignored} ignore regions {'left out' if fmt == 'yolo' else 'kept as crowd'}" if rep.ignored else ""
    console.print(f"exported {labels.name} as {fmt} to {rep.out} ({parts}{extra}): {', '.join(str(f) for f in rep.files)}")
