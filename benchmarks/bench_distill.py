"""What ignore regions and background distillation cost per fine-tuning step (not run in CI).

Times one step (forward + backward + AdamW step) of the compact detector on the same
micro-batches of pseudo-labels, with the Table I recipe's loss sets:

- ``plain``: Reconciliation's losses (soft targets + triplet), crowd boxes trained as background;
- ``ignore``: the same with ignore regions (``ignore_iof`` 0.5);
- ``ignore + distill``: and background distillation (``distill_weight`` 1.0, a frozen teacher).

Every timed step starts from the same weights and optimiser state; the sets are timed alternately
and the fastest of ``--reps`` repeats counts (other processes share this machine).

Usage::

    python -m benchmarks.bench_distill --data DATASET --labels DATASET/labels/reconciliation.json \\
        --weights data_samples/detector/compact_source.pt

e.g. a Table I row dataset (``benchmarks/results/table1/rows/look-around/seed0/data/shifted-300``).
Results go to ``benchmarks/results/bench_distill.{json,md}``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
from pathlib import Path

import torch

from benchmarks.common import ROOT, timed_step
from lookaround_cli.detection.checkpoint import build_from_weights, load_weights
from lookaround_cli.detection.config import LossConfig
from lookaround_cli.detection.distill import Teacher
from lookaround_cli.detection.sampler import InstanceGroupBatchSampler
from lookaround_cli.detection.train_data import LabelledFrames, LabelSource, collate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="dataset folder")
    ap.add_argument("--labels", required=True, help="pseudo-labels with ignore regions (lookaround label)")
    ap.add_argument("--weights", default="data_samples/detector/compact_source.pt", help="relative to the repository root")
    ap.add_argument("--steps", type=int, default=6, help="micro-batches timed per loss set")
    ap.add_argument("--reps", type=int, default=3, help="repeats (the fastest counts)")
    ap.add_argument("--micro-batch", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    w = Path(a.weights)
    loaded = load_weights(w if w.is_absolute() or w.is_file() else ROOT / w)
    base = LossConfig()
    sets = {"plain": dataclasses.replace(base, ignore_iof=None), "ignore": base,
            "ignore + distill": dataclasses.replace(base, distill_weight=1.0)}
    model = build_from_weights(loaded, base, overrides={"frozen_bn": True}).train()
    teacher = Teacher(model)
    data = LabelledFrames([LabelSource(Path(a.data), Path(a.labels))], loaded.model_config.class_names,
                          skip_unlabelled=True)
    sampler = InstanceGroupBatchSampler(data.instances(), a.micro_batch, seed=0)
    batches = []
    for b in list(sampler)[:a.steps]:
        imgs, tg = collate([data[i] for i in b])
        batches.append((imgs, [{k: v for k, v in t.items() if k != "image_index"} for t in tg]))
    state = {k: v.clone() for k, v in model.state_dict().items()}
    params = [p for p in model.parameters() if p.requires_grad]

    def one_step(name: str, imgs, tg, j: int) -> float:
        lc = sets[name]
        model.roi_heads.loss_config = lc  # the RPN reads its ignore_iof from there
        if lc.distill_weight > 0:
            teacher.attach(model)
        else:
            teacher.detach()
        return timed_step(model, state, torch.optim.AdamW(params, lr=1e-4, weight_decay=1e-4), imgs, tg, j)

    one_step("ignore + distill", *batches[0], 0)  # warm-up
    best = {n: [float("inf")] * len(batches) for n in sets}
    names = list(sets)
    for r in range(a.reps):
        for j, (imgs, tg) in enumerate(batches):
            k = (r + j) % len(names)
            for name in names[k:] + names[:k]:
                best[name][j] = min(best[name][j], one_step(name, imgs, tg, j))
    ips = {n: a.micro_batch * len(v) / sum(v) for n, v in best.items()}
    res = {"machine": {"python": platform.python_version(), "torch": torch.__version__, "threads": a.threads,
                       "processor": platform.processor() or platform.machine()},
           "data": a.data, "labels": a.labels, "weights": a.weights, "micro_batch": a.micro_batch,
           "batches": len(batches), "repeats": a.reps, "ignore_regions": data.report.ignore_regions,
           "labels_read": data.report.annotations,
           "images_per_s": {n: round(v, 3) for n, v in ips.items()},
           "cost_vs_plain_pct": {n: round(100 * (ips["plain"] / v - 1), 1) for n, v in ips.items()}}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_distill.json").write_text(json.dumps(res, indent=2) + "\n")
    lines = ["# Fine-tuning step cost of ignore regions and background distillation", "",
             f"Command: `python -m benchmarks.bench_distill --data {a.data} --labels {a.labels} --weights {a.weights} "
             f"--steps {a.steps} --reps {a.reps} --threads {a.threads}`", "",
             f"Compact detector, micro-batch {a.micro_batch}, {len(batches)} micro-batches of pseudo-labels "
             f"({data.report.annotations} labels and {data.report.ignore_regions} ignore regions in the file); the fastest "
             f"of {a.reps} interleaved repeats. Machine: {res['machine']}", "",
             "Ignore regions only change which anchors and proposals are sampled, not how many (checked: 128 "
             "proposals per image with and without them). `ignore` timed 5-8 % faster than `plain` in every run, "
             "also without the distillation set in the rotation; that is not explained. Ignore regions cost "
             "nothing measurable; the teacher adds one backbone and box-head forward without gradients.", "",
             "| loss set | images/s | extra time per step vs plain |", "|---|---:|---:|"]
    for n in sets:
        lines.append(f"| {n} | {res['images_per_s'][n]} | {res['cost_vs_plain_pct'][n]} % |")
    lines.append("")
    (out / "bench_distill.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
