#!/usr/bin/env bash
# Reproduce data_samples/detector/compact_viewdep.pt, the off-the-shelf detector of the view-dependent
# family: the compact detector pretrained from scratch on *photo-like* views of viewdep-source scenes only
# (eye height, front or three-quarter side, typical photo distances, unoccluded and untruncated, as
# internet photos are: `lookaround sim photos`), then scored on unseen viewdep-target scenes both from the
# robot's viewpoints (`sim testset`) and from photo-like ones (`sim photos`).
# CPU only, one torch thread; 58 minutes of training on a busy 2-core machine (load 7-10), about 70 in all.
# Usage: bash data_samples/detector/make_viewdep_detector.sh [WORK_DIR]   (DATA_ONLY=1: stop after the data)
set -euo pipefail
PY=${PY:-.venv/bin/python}
W=${1:-/tmp/lookaround-viewdep-detector}
L="$PY -m lookaround_cli"
HERE=$(dirname "$0")
mkdir -p "$W"

scene() {  # style seed
  [ -f "$W/scenes/$1-$2/scene.json" ] || $L sim scene --out "$W/scenes/$1-$2" --style "$1" --seed "$2" > /dev/null
}
photos() {  # style seed n out
  scene "$1" "$2"
  [ -f "$W/data/$4/dataset.json" ] || $L sim photos "$W/scenes/$1-$2" --n "$3" --seed "$2" --out "$W/data/$4" > /dev/null
}
views() {  # style seed n out   (random navigable robot viewpoints)
  scene "$1" "$2"
  [ -f "$W/data/$4/dataset.json" ] || $L sim testset "$W/scenes/$1-$2" --n "$3" --seed "$2" --out "$W/data/$4" > /dev/null
}

# training: 20 viewdep-source scenes x 75 photo-like views (320x240); validation (best-epoch rule): 1 other
# source scene's photo-like views (the pretraining world's own held-out photos, never a target scene)
for s in $(seq 1 20); do photos viewdep-source "$s" 75 "train-photos-$s"; done
photos viewdep-source 50 100 val-photos
# tests: 2 unseen viewdep-target scenes, each from robot viewpoints and from photo-like viewpoints
for s in 100 101; do
  views viewdep-target "$s" 100 "test-robot-$s"
  photos viewdep-target "$s" 100 "test-photos-$s"
done
[ -n "${DATA_ONLY:-}" ] && exit 0

TRAIN=""
for s in $(seq 1 20); do TRAIN="$TRAIN $W/data/train-photos-$s"; done
# supervised pretraining from scratch with compact_source.pt's recipe (pretrain.toml), one more epoch
# (the photo set is as large, 1500 images), best epoch by mAP@50 on val-photos
$L finetune $TRAIN --arch compact --min-size 180 --max-size 240 --config "$HERE/pretrain.toml" --epochs 4 \
  --out "$W/run" --val "$W/data/val-photos" ${EXTRA:-}

# the committed file: model only, float16 weights (loading casts them back to float32)
OUT=${OUT:-$HERE/compact_viewdep.pt}
$PY -c "from lookaround_cli.detection.checkpoint import export_checkpoint as e; e('$W/run/model.pt', '$OUT', half=True)"

for t in val-photos test-robot-100 test-photos-100 test-robot-101 test-photos-101; do
  $L eval --weights "$OUT" --dataset "$W/data/$t" --detector compact_viewdep --precision fp32 --out "$W/eval/$t" --overwrite
done
