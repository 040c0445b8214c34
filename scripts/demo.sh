#!/usr/bin/env bash
# The README's main job on the bundled sample (data_samples/): ingest a simulator log recorded as a
# ROS 2 MCAP bag, inspect it, check its poses, and turn detections into 3D-consistent pseudo-labels.
set -euo pipefail
PY="${1:-.venv/bin/python}"
L="$PY -m lookaround_cli"
OUT="${DEMO_OUT:-demo_out}"
LOG=data_samples/logs/target-seed3-random-goals
mkdir -p "$OUT"

echo "== 1. what is in the log"
$L info "$LOG"

echo "== 2. ingest it into a dataset (poses from TF, ground truth attached) and check the poses"
$L ingest "$LOG" --out "$OUT/dataset" --overwrite --check-poses

echo "== 3. the dataset"
$L info "$OUT/dataset"

echo "== 4. Disagreement Reconciliation on detections with view-dependent class noise"
$L label "$OUT/dataset" --detections gt-noisy:0 --method reconciliation --out "$OUT/labels/reconciliation.json" --overwrite
$L label "$OUT/dataset" --detections gt-noisy:0 --method self-training --out "$OUT/labels/self-training.json" --overwrite --no-artefacts

echo
echo "Pictures: $OUT/labels/reconciliation_maps/ (side-by-side detections vs pseudo-labels, top-down"
echo "disagreement and occupancy maps, PLY voxel maps), data_samples/pictures/ (rendered frames, top-down maps)."
