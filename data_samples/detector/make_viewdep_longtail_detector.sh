#!/usr/bin/env bash
# Reproduce data_samples/detector/compact_viewdep_longtail.pt: compact_viewdep_wide.pt warm-started on
# its own wide photo-like distribution (75 %) plus a long tail of the views internet photo collections
# also hold, more rarely (25 %): any side of the object (backs included), a camera from knee to standing
# height, subjects half hidden. Why: compact_viewdep*.pt never saw an object's back or a low camera, so
# from the robot's views they *miss* objects (no detection) instead of naming them inconsistently; the
# modal class cannot be right when no view detects the object (issue 19, benchmarks/results/premise.md).
#   wide:      --fill 0.08,0.95 --eye-height 1.25,1.85 --max-angle 70 --min-visible 0.6 (make_viewdep_wide_detector.sh)
#   long tail: --fill 0.08,0.95 --eye-height 0.8,1.85  --max-angle 180 --min-visible 0.4
# Still untruncated and at photo distances (fill), at a phone's FOV: never the robot's camera.
# Validation (best-epoch rule): 100 wide + 34 long-tail photo views of viewdep-source scene 50, never a
# target scene. CPU only; THREADS torch threads (2 on an idle 2-core machine, else 1).
# Usage: bash data_samples/detector/make_viewdep_longtail_detector.sh [WORK_DIR]   (DATA_ONLY=1: stop after the data)
set -euo pipefail
PY=${PY:-.venv/bin/python}
W=${1:-/tmp/lookaround-viewdep-longtail-detector}
L="$PY -m lookaround_cli"
HERE=$(dirname "$0")
EPOCHS=${EPOCHS:-2}
THREADS=${THREADS:-1}
N=${N:-75}
NT=${NT:-25}
WIDE="--fill 0.08 0.95 --eye-height 1.25 1.85 --max-angle 70 --min-visible 0.6"
TAIL="--fill 0.08 0.95 --eye-height 0.8 1.85 --max-angle 180 --min-visible 0.4"
mkdir -p "$W"

scene() {  # style seed
  [ -f "$W/scenes/$1-$2/scene.json" ] || $L sim scene --out "$W/scenes/$1-$2" --style "$1" --seed "$2" > /dev/null
}
photos() {  # style seed n seed-offset out settings...
  local style=$1 seed=$2 n=$3 off=$4 out=$5; shift 5
  scene "$style" "$seed"
  [ -f "$W/data/$out/dataset.json" ] || $L sim photos "$W/scenes/$style-$seed" --n "$n" --seed "$(( seed + off ))" "$@" --out "$W/data/$out" > /dev/null
}

# training: 20 viewdep-source scenes x (N wide + NT long-tail) views (320x240); the wide views are
# compact_viewdep_wide.pt's very photos (seed + 1000), the long tail new viewpoints (seed + 2000)
for s in $(seq 1 20); do
  photos viewdep-source "$s" "$N" 1000 "train-wide-$s" $WIDE
  photos viewdep-source "$s" "$NT" 2000 "train-tail-$s" $TAIL
done
photos viewdep-source 50 100 1000 val-wide $WIDE
photos viewdep-source 50 34 2000 val-tail $TAIL
[ -n "${DATA_ONLY:-}" ] && exit 0

TRAIN=""
for s in $(seq 1 20); do TRAIN="$TRAIN $W/data/train-wide-$s $W/data/train-tail-$s"; done
# warm start as make_viewdep_wide_detector.sh does; best epoch by mAP@50 on val-wide + val-tail
$L finetune $TRAIN --weights "$HERE/compact_viewdep_wide.pt" --train-bn --config "$HERE/pretrain.toml" \
  --min-size 180 --max-size 240 --epochs "$EPOCHS" --threads "$THREADS" --out "$W/run" \
  --val "$W/data/val-wide" --val "$W/data/val-tail" ${EXTRA:-}

# the committed file: model only, float16 weights (loading casts them back to float32)
OUT=${OUT:-$HERE/compact_viewdep_longtail.pt}
$PY -c "from lookaround_cli.detection.checkpoint import export_checkpoint as e; e('$W/run/model.pt', '$OUT', half=True)"
for v in val-wide val-tail; do
  $L eval --weights "$OUT" --dataset "$W/data/$v" --detector compact_viewdep_longtail --precision fp32 --out "$W/eval/$v" --overwrite
done
