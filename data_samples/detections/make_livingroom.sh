#!/usr/bin/env bash
# Reproduce data_samples/detections/livingroom_compact_source.json: the bundled sample detector
# (data_samples/detector/compact_source.pt, trained on simulator scenes only) run over every 7th frame
# of the Open3D / ICL-NUIM living room (../shared/data/open3d_livingroom, 31 of 211 frames, 640x480),
# written as COCO results (RLE masks, class_probs) by `lookaround detect --export`. fp32 on the CPU, so
# the numbers do not depend on the machine's bf16 support. About a minute on 2 cores.
# Usage (repository root): bash data_samples/detections/make_livingroom.sh [WORK_DIR]
set -euo pipefail
PY=${PY:-.venv/bin/python}
L="$PY -m lookaround_cli"
W=${1:-/tmp/lookaround-livingroom-detections}
SRC=${LIVINGROOM:-../shared/data/open3d_livingroom}
OUT=data_samples/detections/livingroom_compact_source.json
rm -rf "$W"
$L ingest "$SRC" --out "$W/livingroom" --stride 7
$L detect "$W/livingroom" --weights data_samples/detector/compact_source.pt --detector compact_source \
  --precision fp32 --device cpu --threads 1
$L detect "$W/livingroom" --export "$OUT" --detector compact_source --overwrite
