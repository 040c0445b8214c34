#!/usr/bin/env bash
# Reproduce data_samples/detector/compact_viewdep_wide.pt: compact_viewdep.pt warm-started on a *wider*
# photo-like distribution of viewdep-source scenes (`lookaround sim photos`), still photographer-biased:
#   --fill 0.08,0.95     small subjects in frame too (COCO/internet photos have many small objects)
#   --eye-height 1.25,1.85  a seated to a tall standing photographer (never the robot's 0.88 m camera)
#   --max-angle 70       front, three-quarter and near-side views, never from behind (> 90 deg)
#   --min-visible 0.6    subjects partly hidden by clutter, as in room photos; still untruncated
#   --hfov 65 (default)  a phone camera, not the robot's FOV
# Validation (best-epoch rule): wide photo-like views of one other viewdep-source scene (50), never a
# target scene. CPU only; THREADS torch threads (2 on an idle 2-core machine, else 1).
# Usage: bash data_samples/detector/make_viewdep_wide_detector.sh [WORK_DIR]   (DATA_ONLY=1: stop after the data)
set -euo pipefail
PY=${PY:-.venv/bin/python}
W=${1:-/tmp/lookaround-viewdep-wide-detector}
L="$PY -m lookaround_cli"
HERE=$(dirname "$0")
EPOCHS=${EPOCHS:-2}
THREADS=${THREADS:-1}
N=${N:-75}
WIDE="--fill 0.08 0.95 --eye-height 1.25 1.85 --max-angle 70 --min-visible 0.6"
mkdir -p "$W"

scene() {  # style seed
  [ -f "$W/scenes/$1-$2/scene.json" ] || $L sim scene --out "$W/scenes/$1-$2" --style "$1" --seed "$2" > /dev/null
}
photos() {  # style seed n out
  scene "$1" "$2"
  # seed + 1000: other viewpoints than compact_viewdep.pt's photos of the same scene
  [ -f "$W/data/$4/dataset.json" ] || $L sim photos "$W/scenes/$1-$2" --n "$3" --seed "$(( $2 + 1000 ))" $WIDE --out "$W/data/$4" > /dev/null
}

# training: 20 viewdep-source scenes x N wide photo-like views (320x240), rendered two scenes at a time
for s in $(seq 1 2 20); do
  photos viewdep-source "$s" "$N" "train-wide-$s" &
  photos viewdep-source "$(( s + 1 ))" "$N" "train-wide-$(( s + 1 ))"
  wait
done
photos viewdep-source 50 100 val-wide
[ -n "${DATA_ONLY:-}" ] && exit 0

TRAIN=""
for s in $(seq 1 20); do TRAIN="$TRAIN $W/data/train-wide-$s"; done
# warm start as make_compact_long.sh does: the checkpoint's weights and batch-norm statistics,
# pretrain.toml's optimiser and augmentation; best epoch by mAP@50 on val-wide
$L finetune $TRAIN --weights "$HERE/compact_viewdep.pt" --train-bn --config "$HERE/pretrain.toml" \
  --min-size 180 --max-size 240 --epochs "$EPOCHS" --threads "$THREADS" --out "$W/run" --val "$W/data/val-wide" ${EXTRA:-}

# the committed file: model only, float16 weights (loading casts them back to float32)
OUT=${OUT:-$HERE/compact_viewdep_wide.pt}
$PY -c "from lookaround_cli.detection.checkpoint import export_checkpoint as e; e('$W/run/model.pt', '$OUT', half=True)"
$L eval --weights "$OUT" --dataset "$W/data/val-wide" --detector compact_viewdep_wide --precision fp32 --out "$W/eval/val-wide" --overwrite
