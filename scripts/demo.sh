#!/usr/bin/env bash
# The README's main job on the bundled sample data (data_samples/): ingest a simulator log recorded as
# a ROS 2 MCAP bag and inspect it, then the quick preset of the paper's Table I: the Look Around policy
# explores the bundled target-style scene with the off-the-shelf detector, and the detector is
# fine-tuned on self-training and on Disagreement Reconciliation pseudo-labels and scored on an unseen
# target-style scene (explore -> ingest -> detect -> label -> finetune -> eval).
set -euo pipefail
PY="${1:-.venv/bin/python}"
L="$PY -m lookaround_cli"
OUT="${DEMO_OUT:-demo_out}"
LOG=data_samples/logs/target-seed3-random-goals
mkdir -p "$OUT"
# one torch thread: on a 2-core machine OpenMP threads of parallel jobs otherwise spin-wait
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"

echo "== 1. what is in the bundled log"
$L info "$LOG"

echo "== 2. ingest it into a dataset (poses from TF, ground truth attached) and check the poses"
$L ingest "$LOG" --out "$OUT/dataset" --overwrite --check-poses

echo "== 3. the dataset"
$L info "$OUT/dataset"

echo "== 4. Table I, quick preset (a rerun resumes; a run of another config or version there is replaced)"
$L bench table1 --quick --out "$OUT/table1" --overwrite
