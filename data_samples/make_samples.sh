#!/usr/bin/env bash
# Regenerates everything in data_samples/ (run from the repository root). Deterministic: the same
# code and seeds give the same scenes; the logs also depend on the policy/planner code.
set -euo pipefail
L="${LOOKAROUND:-.venv/bin/python -m lookaround_cli}"
D=data_samples
rm -rf "$D/scenes" "$D/logs" "$D/pictures"
$L sim scene --seed 1 --style source --out "$D/scenes/source-seed1"
$L sim scene --seed 3 --style target --out "$D/scenes/target-seed3"
$L sim scene --seed 3 --style shifted --out "$D/scenes/shifted-seed3"  # the quick Table I preset explores it
$L sim record "$D/scenes/source-seed1" --policy frontier --steps 119 --seed 0 --compressed --no-depth-noise --out "$D/logs/source-seed1-frontier"
$L sim record "$D/scenes/target-seed3" --policy random-goals --steps 119 --seed 0 --compressed --no-depth-noise --out "$D/logs/target-seed3-random-goals"
for s in source-seed1 target-seed3; do
  P="$D/pictures/${s%%-*}"
  $L sim render "$D/scenes/$s" --n 3 --seed 1 --out "$P"
  rm -f "$P"/frame_0[12]_*.png  # keep frame 00 as separate files; the sheet shows all three views
  cp "$D/scenes/$s/topdown.png" "$P/topdown.png"
done
cp "$D/logs/source-seed1-frontier/trajectory.png" "$D/pictures/source/trajectory.png"
cp "$D/logs/target-seed3-random-goals/trajectory.png" "$D/pictures/target/trajectory.png"
