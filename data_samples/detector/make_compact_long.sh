#!/usr/bin/env bash
# Reproduce data_samples/detector/compact_source_long.pt: compact_source.pt trained further on the same
# source-style data (a warm restart: the pretraining recipe of pretrain.toml, BatchNorm trainable,
# 5 more epochs), the stronger off-the-shelf detector of benchmarks/table1_long_detector.yaml.
# CPU only, one torch thread; about an hour of training on a busy 2-core machine.
# Usage: bash data_samples/detector/make_compact_long.sh [WORK_DIR]
set -euo pipefail
PY=${PY:-.venv/bin/python}
W=${1:-/tmp/lookaround-compact-detector}
L="$PY -m lookaround_cli"
HERE=$(dirname "$0")
EPOCHS=${EPOCHS:-5}

# the same scenes and views as make_compact_detector.sh (deterministic; skipped when already there)
DATA_ONLY=1 PY="$PY" bash "$HERE/make_compact_detector.sh" "$W"

TRAIN=""
for s in 1 2 3 4 5 6 7 8 9 10; do TRAIN="$TRAIN $W/data/train-source-$s"; done
$L finetune $TRAIN --weights "$HERE/compact_source.pt" --train-bn --config "$HERE/pretrain.toml" \
  --epochs "$EPOCHS" --out "$W/run-long" --val "$W/data/val-source" ${EXTRA:-}

OUT=${OUT:-$HERE/compact_source_long.pt}
$PY -c "from lookaround_cli.detection.checkpoint import export_checkpoint as e; e('$W/run-long/model.pt', '$OUT', half=True)"

for t in val-source test-source-60 test-source-61 test-target-100 test-target-101; do
  $L eval --weights "$OUT" --dataset "$W/data/$t" --detector compact_source_long --precision fp32 --out "$W/eval-long/$t" --overwrite
done
