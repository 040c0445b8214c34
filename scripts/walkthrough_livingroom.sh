#!/usr/bin/env bash
# The real-recording walkthrough of docs/your-detector.md, step by step (run from the repository root).
# Needs ../shared/data/open3d_livingroom (or LIVINGROOM=...). About 3 minutes on 2 CPU cores.
# Usage: bash scripts/walkthrough_livingroom.sh [WORK_DIR]   (default /tmp/lookaround-walkthrough)
set -euo pipefail
L="${LOOKAROUND:-.venv/bin/python -m lookaround_cli}"
W=${1:-/tmp/lookaround-walkthrough}
SRC=${LIVINGROOM:-../shared/data/open3d_livingroom}
DS="$W/livingroom"
rm -rf "$W"
# 1. the recording: every 7th frame (31 of 211, 640x480, Open3D trajectory.log poses)
$L ingest "$SRC" --out "$DS" --stride 7
# 2. another detector's predictions (COCO results with RLE masks) into the detection cache
$L detect "$DS" --import data_samples/detections/livingroom_compact_source.json --detector compact-source \
  --classes "couch,potted plant,bed,toilet,tv,dining table"
# 3. 3D-consistent pseudo-labels, also as an Ultralytics YOLO-seg dataset
$L label "$DS" -d compact-source --export yolo
# 4. the label-free consistency score of the imported detections on the map's instances
$L eval --consistency --dataset "$DS" --detections compact-source --labels "$DS/labels/reconciliation.json"
# 5. a short fine-tune of the detector that made the predictions, on the pseudo-labels
$L finetune "$DS:labels/reconciliation.json" --weights data_samples/detector/compact_source.pt --out "$W/finetuned" \
  --epochs 3 --seed 0 --workers 0
# 6. its detections, and the score again on the same instances
$L detect "$DS" --weights "$W/finetuned/model.pt" --detector finetuned --precision fp32
$L eval --consistency --dataset "$DS" --detections finetuned --labels "$DS/labels/reconciliation.json"
