#!/usr/bin/env bash
# The issue-20 runs of PROTOCOL.md, from the repository root. STAGE=train|eval|all (default all).
# Work folder W (default benchmarks/_work/lookaround_policy, gitignored); a rerun resumes training.
set -euo pipefail
PY=${PY:-.venv/bin/python}
L="$PY -m lookaround_cli"
W=${W:-benchmarks/_work/lookaround_policy}
HERE=benchmarks/lookaround_policy
STEPS=${STEPS:-60000}
STAGE=${STAGE:-all}
export OMP_NUM_THREADS=1
mkdir -p "$W"
train() {  # reward
  local out="$W/run-$1" resume=""
  [ -d "$out" ] && resume="--resume"  # a finished run resumes to the same STEPS at once
  $L explore train --scenes viewdep-target:1-8 --steps "$STEPS" --out "$out" --reward "$1" --lr 3e-4 --epochs 8 \
    --seed 0 --threads 1 --checkpoint-every 5000 --scene-cache "$W/scenes" --config "$HERE/train.toml" $resume
}
if [ "$STAGE" = train ] || [ "$STAGE" = all ]; then
  train view-change & train disagreement; wait
fi
if [ "$STAGE" = eval ] || [ "$STAGE" = all ]; then
  EV="--scenes viewdep-target:300-304 --episodes 2 --scene-cache $W/scenes --config $HERE/train.toml"
  $L explore eval $EV --policy "$W/run-view-change" --policy "$W/run-disagreement" --policy untrained --policy frontier \
    --policy random-goals --policy greedy-disagreement --stochastic --out "$W/eval-stochastic"
  $L explore eval $EV --policy "$W/run-view-change" --policy random-goals --no-stochastic --out "$W/eval-mean-goal"
  $L explore eval $EV --policy "$W/run-view-change" --policy "$W/run-disagreement" --policy untrained --policy frontier \
    --policy random-goals --policy greedy-disagreement --stochastic --detector data_samples/detector/compact_viewdep_longtail.pt \
    --out "$W/eval-detector"
  $PY -m benchmarks.policy_acceptance --work "$W"
fi
