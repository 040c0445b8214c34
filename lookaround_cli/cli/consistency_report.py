"""``lookaround eval --consistency``: the label-free consistency score (argument handling and printing only)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from lookaround_cli.cli.progress import console
from lookaround_cli.errors import InputError


def run_consistency(dataset: Optional[Path], detections: Optional[str], weights: Optional[str], detector: Optional[str],
                    labels: Optional[Path],
                    out: Optional[Path], arch: Optional[str], batch_size: int, device: str, precision: str,
                    overwrite: bool) -> None:
    """Score a detector's cross-view consistency on a dataset's map instances; write JSON + Markdown.

    Raises:
        InputError: missing --dataset, or not exactly one of --detections / --weights.
    """
    from lookaround_cli.cli.detect_cmd import rate_progress
    from lookaround_cli.evaluation.view_agreement import check_report_dir
    from lookaround_cli.io.dataset import Dataset
    from lookaround_cli.labeling.map_consistency import ConsistencyConfig, measure_map_consistency, write_consistency_report

    if dataset is None:
        raise InputError("--consistency needs --dataset DIR (the frames whose map instances are scored)")
    if (detections is None) == (weights is None):
        raise InputError("--consistency needs exactly one of --detections NAME (a `detect` cache) or --weights CKPT (detect first)")
    ds = Dataset(dataset)
    name = detections
    if weights is not None:
        name = detector or (Path(weights).stem if weights.upper() != "DEFAULT" else f"coco-{arch or 'maskrcnn_resnet50_fpn'}")
    assert name is not None
    out = out or ds.root / "reports" / f"consistency-{name.replace(':', '-')}"
    check_report_dir(out, True, "consistency.json", "lookaround-map-consistency")  # a rerun replaces its own report
    if weights is not None:
        from lookaround_cli.detection.cache import run_detection
        from lookaround_cli.detection.config import InferenceConfig
        from lookaround_cli.detection.inference import Detector

        det = Detector.from_weights(weights, None, arch, None, InferenceConfig(batch_size=batch_size, device=device, precision=precision))
        with rate_progress(f"detect {name}", "frames") as update:
            run_detection(ds, name, det, overwrite, progress=lambda d, t: update(d, t))
    with rate_progress(f"consistency {name}", "frames") as update:
        res = measure_map_consistency(ds, name, ConsistencyConfig(), labels,
                                      progress=lambda stage, d, t: update(d, t, stage=stage))
    paths = write_consistency_report(res, out, overwrite=True)
    s = res.summary
    cons = "n/a" if s["consistency"] is None else f"{s['consistency']:.3f}"
    agree = "n/a" if s["agreement_median"] is None else f"{s['agreement_median']:.2f}"
    rate = "n/a" if s["detection_rate_mean"] is None else f"{100 * s['detection_rate_mean']:.1f} %"
    console.print(f"consistency of {name}: {cons} over {s['instances']} map instances "
                  f"(agreement median {agree}, detection rate mean {rate}); no ground truth used")
    for n in res.notes:
        console.print(f"[yellow]note:[/] {n}")
    console.print(f"report: {paths['markdown']}")
