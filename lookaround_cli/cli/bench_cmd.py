"""`lookaround bench`: experiments over the whole pipeline (the paper's Table I)."""

from __future__ import annotations

import shlex
import sys
import time
from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from lookaround_cli.cli.app import app
from lookaround_cli.cli.progress import console, progress_bar

bench_app = typer.Typer(help="Experiments over the whole pipeline.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


@bench_app.command("table1")
def table1_cmd(
    config: Optional[Path] = typer.Option(None, "--config", "-c", help="YAML/TOML/JSON with the experiment (see benchmarks/table1.yaml); over the preset."),
    out: Path = typer.Option(Path("benchmarks/results/table1"), "--out", "-o", help="Output folder (resumable: rerun to continue)."),
    quick: bool = typer.Option(False, "--quick", help="The quick preset: one row (Look Around), two columns (self-training, reconciliation), the bundled target scene; a few minutes."),
    steps: Optional[int] = typer.Option(None, "--steps", min=1, help="Exploration steps per scene (frames per row = scenes x (steps + 1))."),
    epochs: Optional[int] = typer.Option(None, "--epochs", min=1, help="Fine-tuning epochs of every cell."),
    test_views: Optional[int] = typer.Option(None, "--test-views", min=1, help="Viewpoints per test scene."),
    jobs: Optional[int] = typer.Option(None, "--jobs", "-j", min=1, help="Cells fine-tuned in parallel processes."),
    detector: Optional[str] = typer.Option(None, "--detector", help="The off-the-shelf detector checkpoint."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Start again when --out holds a run of another config."),
) -> None:
    """Reproduce the paper's Table I: exploration policies x perception methods, mAP@50 on unseen test scenes.

    Each cell runs explore -> ingest -> detect -> label -> finetune -> eval; writes table1.md, table1.json,
    per-cell reports and pictures into --out.
    """
    from lookaround_cli.bench.config import QUICK, Table1Config, load_table1_config
    from lookaround_cli.bench.table1 import run_table1
    from lookaround_cli.io.output_dir import check_not_input

    check_not_input(out, [config, Path(detector) if detector else None])
    base = QUICK if quick else Table1Config()
    cfg = load_table1_config(config, base, {"steps_per_scene": steps, "test_views": test_views, "jobs": jobs, "detector": detector,
                                            "finetune": None if epochs is None else {"epochs": epochs}})
    t0 = time.time()

    def log(msg: str) -> None:
        console.print(f"[dim]{time.strftime('%H:%M:%S')} {time.time() - t0:6.0f} s[/] {msg}")

    doc = run_table1(cfg, out, overwrite=overwrite, log=log, preset="quick" if quick else ("config" if config else "full"),
                     bar=lambda d, u: progress_bar(d, unit=u), command="lookaround " + " ".join(shlex.quote(a) for a in sys.argv[1:]))
    t = Table(title=f"Table I: mAP@50 (%) on the unseen test scenes; off-the-shelf {100 * doc['off_the_shelf']['map50']:.2f}")
    t.add_column("exploration policy")
    for c in cfg.columns:
        t.add_column(c, justify="right")
    for row in doc["rows"]:
        vals = []
        for c in cfg.columns:
            st = doc["table"][row].get(c)
            vals.append("-" if st is None else f"{st['mean']:.2f}" + (f" ± {st['std']:.2f}" if st["n"] > 1 else ""))
        t.add_row(row, *vals)
    console.print(t)
    console.print(f"table: {Path(out) / 'table1.md'}; every number: {Path(out) / 'table1.json'}")
    console.print(f"pictures: {', '.join(str(Path(out) / p) for p in doc['pictures'])}")


@bench_app.command("consistency", no_args_is_help=True)
def consistency_cmd(
    dataset: Path = typer.Argument(..., help="Dataset with ground truth (annotations/ground_truth.json with instance_id per annotation)."),
    detections: str = typer.Option(..., "--detections", "-d", help="Detections to measure: a `detect` cache name, gt or gt-noisy[:SEED]."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Report folder (default: DATASET/reports/agreement-NAME)."),
    gt: Optional[Path] = typer.Option(None, "--gt", help="Ground-truth COCO JSON (default: DATASET/annotations/ground_truth.json)."),
    iou: float = typer.Option(0.5, "--iou", help="IoU a detection needs to match a ground-truth object (any class)."),
    match: str = typer.Option("mask", "--match", help="mask or box IoU."),
    score_threshold: float = typer.Option(0.5, "--score-threshold", help="Ignore detections scoring lower."),
    min_views: int = typer.Option(3, "--min-views", min=1, help="Measure objects seen in at least this many frames."),
    classes: Optional[str] = typer.Option(None, "--classes", help="Task classes for gt/gt-noisy (names, comma-separated, or a file)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an earlier report in --out."),
) -> None:
    """The premise measurement: does the detector label the same object alike from different views?

    Per true object seen in >= --min-views frames: detection rate, view agreement (detected views of its
    modal class), whether the modal class is right, entropy of its pooled class distribution; and all of it
    by viewing distance, angle to the object's front, truncation and occlusion. Writes agreement.json,
    agreement.md and agreement.png.
    """
    from lookaround_cli.cli.detect_cmd import split_names
    from lookaround_cli.evaluation.view_agreement import AgreementConfig, check_report_dir, measure_view_agreement, write_agreement_report
    from lookaround_cli.io.dataset import Dataset

    cfg = AgreementConfig(iou=iou, match=match, score_threshold=score_threshold, min_views=min_views).validate()
    ds = Dataset(dataset)
    out = out or ds.root / "reports" / f"agreement-{detections.replace(':', '-')}"
    check_report_dir(out, overwrite)  # before the work
    with progress_bar(f"view agreement {detections}", "frames") as update:
        res = measure_view_agreement(ds, detections, cfg, split_names(classes), gt, progress=update)
    paths = write_agreement_report(res, out, overwrite=overwrite)
    s = res.summary
    t = Table(title=f"view agreement of {detections} ({s['objects']} objects seen in >= {min_views} views)")
    for col in ("class", "objects", "detected (median)", "agreement (median)", "modal right"):
        t.add_column(col, justify="left" if col == "class" else "right")

    def pct(x: Optional[float]) -> str:
        return "n/a" if x is None else f"{100 * x:.1f} %"

    for name, c in {**res.per_class, "all": s}.items():
        t.add_row(name, str(c["objects"]), pct(c["detection_rate_median"]),
                  "n/a" if c["agreement_median"] is None else f"{c['agreement_median']:.2f}", pct(c["modal_correct_share"]))
    console.print(t)
    for n in res.notes:
        console.print(f"[yellow]note:[/] {n}")
    console.print(f"report: {paths['markdown']}; plot: {paths['png']}")
