"""How much of its accuracy the off-the-shelf detector keeps in each style family, and which style
factors make the gap (so that Table I runs in a domain where label-free adaptation can start).

For every family (and for the source family with one group of target factors swapped in), two
unseen scenes (seeds 400, 401), ``--views`` random viewpoints each at 320x240; box mAP@50 of
``data_samples/detector/compact_source.pt`` on the pooled views.

Run: ``.venv/bin/python -m benchmarks.bench_domain_gap [--views 40]``.
Writes ``benchmarks/results/domain_gap.json`` and ``benchmarks/results/domain_gap.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import torch

from benchmarks.common import ROOT

from lookaround_cli.bench.table1 import evaluate_on
from lookaround_cli.sim import styles as S
from lookaround_cli.sim.generator import generate_apartment
from lookaround_cli.sim.recorder import write_testset
from lookaround_cli.sim.simulator import SimConfig


def variants() -> dict[str, S.Style]:
    src, tgt = S.STYLES["source"], S.STYLES["target"]
    return {
        "source": src,
        "shifted (Table I)": S.STYLES["shifted"],
        "target": tgt,
        "mild (source + target light, camera, noise)": S.STYLES["mild"],
        "source + target colours, textures": dataclasses.replace(src, palettes=tgt.palettes, textures=tgt.textures,
                                                                  color_jitter=tgt.color_jitter),
        "source + target shapes, sizes": dataclasses.replace(src, templates=tgt.templates, size_range=tgt.size_range),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--views", type=int, default=40)
    ap.add_argument("--seeds", default="400,401")
    ap.add_argument("--weights", default=str(ROOT / "data_samples" / "detector" / "compact_source.pt"))
    ap.add_argument("--tag", default="", help="results go to domain_gap_TAG.json/.md (default: domain_gap.json/.md)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    seeds = [int(s) for s in args.seeds.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, style in variants().items():
            t0 = time.time()
            sets = []
            for seed in seeds:
                d = Path(tmp) / f"{len(rows)}-{seed}"
                write_testset(generate_apartment(seed, style), d, args.views, SimConfig(seed=seed), min_objects=1)
                sets.append(d)
            per = [evaluate_on(args.weights, [d], "gap", d / "eval", 1) for d in sets]
            pooled = evaluate_on(args.weights, sets, "gap", Path(tmp) / f"eval-{len(rows)}", 1)
            r = {"family": name, "map50": round(100 * pooled["map50"], 2), "map": round(100 * pooled["map"], 2),
                 "per_scene_map50": [round(100 * p["map50"], 2) for p in per], "images": pooled["num_images"],
                 "gt_boxes": pooled["num_gt"], "wall_s": round(time.time() - t0, 1)}
            print(json.dumps(r), flush=True)
            rows.append(r)
    src = rows[0]["map50"]
    out = {"benchmark": "domain gap of the off-the-shelf detector", "weights": str(Path(args.weights).relative_to(ROOT)),
           "views_per_scene": args.views, "scene_seeds": seeds, "rows": rows}
    res = ROOT / "benchmarks" / "results"
    res.mkdir(parents=True, exist_ok=True)
    stem = f"domain_gap_{args.tag}" if args.tag else "domain_gap"
    (res / f"{stem}.json").write_text(json.dumps(out, indent=2) + "\n")
    lines = ["# Domain gap of the off-the-shelf detector", "",
             f"`compact_source.pt` (trained on source-style scenes only), box mAP@50 (%) on {args.views} random views in each "
             f"of {len(seeds)} unseen scenes (seeds {', '.join(map(str, seeds))}) per family, 320x240. "
             f"`python -m benchmarks.bench_domain_gap --views {args.views} --seeds {args.seeds}"
             + (f" --tag {args.tag}" if args.tag else "") + "`.", "",
             "| family | mAP@50 | kept of source | per scene | mAP@[.5:.95] | GT boxes |", "|---|---:|---:|---|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['family']} | {r['map50']:.2f} | {100 * r['map50'] / src:.0f} % | "
                     f"{' / '.join(f'{x:.1f}' for x in r['per_scene_map50'])} | {r['map']:.2f} | {r['gt_boxes']} |")
    kept = {r["family"]: f"{100 * r['map50'] / src:.0f} %" for r in rows}
    if args.tag:  # the reading below is of the default run; another run states its own numbers only
        lines += ["", f"Kept of source: target {kept['target']}, shifted {kept['shifted (Table I)']}, mild "
                  f"{kept['mild (source + target light, camera, noise)']}. See `domain_gap.md` for the reading of the "
                  "default run.", ""]
    else:
        lines += ["", f"On the full `target` family the detector keeps {kept['target']} of its source accuracy "
                  "(a few points of mAP@50), and its pseudo-labels are almost all wrong (class-aware precision about 1 % in "
                  "a quick Table I run): no label-free method can start from there. Colours and textures are the largest "
                  "single factor, then light, camera and noise; furniture shapes alone cost little. The `shifted` family "
                  f"(source colours and textures, everything else from `target`) keeps {kept['shifted (Table I)']}: "
                  "a detector that is often right and inconsistent across views, the regime of the paper's COCO detector in "
                  "Gibson scenes. Table I explores and tests in it. The `mild` family (the source scene of the seed under target "
                  f"light, camera and noise) keeps {kept['mild (source + target light, camera, noise)']}; the "
                  "`table1_mild_gap` ablation runs in it. Scene-to-scene spread is large (see the per-scene column).", ""]
    (res / f"{stem}.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
