#!/usr/bin/env bash
# Reproduce data_samples/detector/compact_source.pt: pretrain the compact detector on ground truth of
# source-style simulator scenes, then score it on held-out source-style and target-style scenes.
# CPU only, one torch thread (on a busy shared machine OpenMP threads spin-wait and run 4x slower);
# about 40 minutes of training on a busy 2-core machine.
# Usage: bash data_samples/detector/make_compact_detector.sh [WORK_DIR]   (DATA_ONLY=1: stop after the data)
set -euo pipefail
PY=${PY:-.venv/bin/python}
W=${1:-/tmp/lookaround-compact-detector}
L="$PY -m lookaround_cli"
HERE=$(dirname "$0")
mkdir -p "$W"

scene() {  # style seed
  [ -f "$W/scenes/$1-$2/scene.json" ] || $L sim scene --out "$W/scenes/$1-$2" --style "$1" --seed "$2" > /dev/null
}
views() {  # style seed n out
  scene "$1" "$2"
  [ -f "$W/data/$4/dataset.json" ] || $L sim testset "$W/scenes/$1-$2" --n "$3" --seed "$2" --out "$W/data/$4" > /dev/null
}

# training: 10 source scenes x 150 random viewpoints (320x240); validation (best-epoch rule): 1 other source scene
for s in 1 2 3 4 5 6 7 8 9 10; do views source "$s" 150 "train-source-$s"; done
views source 50 100 val-source
# tests: 2 unseen source-style scenes and 2 unseen target-style scenes
views source 60 100 test-source-60
views source 61 100 test-source-61
views target 100 100 test-target-100
views target 101 100 test-target-101
[ -n "${DATA_ONLY:-}" ] && exit 0   # make_compact_long.sh: only the data

TRAIN=""
for s in 1 2 3 4 5 6 7 8 9 10; do TRAIN="$TRAIN $W/data/train-source-$s"; done
# supervised pretraining from scratch (recipe in pretrain.toml), model input 240x180, plain Mask R-CNN
# losses (ground truth: no soft targets, no triplet), best epoch by mAP@50 on val-source (never a test set)
$L finetune $TRAIN --arch compact --min-size 180 --max-size 240 --config "$HERE/pretrain.toml" \
  --out "$W/run" --val "$W/data/val-source" ${EXTRA:-}

# the committed file: model only, float16 weights (loading casts them back to float32)
OUT=${OUT:-$HERE/compact_source.pt}
$PY -c "from lookaround_cli.detection.checkpoint import export_checkpoint as e; e('$W/run/model.pt', '$OUT', half=True)"

for t in val-source test-source-60 test-source-61 test-target-100 test-target-101; do
  $L eval --weights "$OUT" --dataset "$W/data/$t" --detector compact_source --precision fp32 --out "$W/eval/$t" --overwrite
done
