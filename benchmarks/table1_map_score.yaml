# Ablation of table1_more_scenes (the same explore scenes, start poses, noise seeds and frames): the
# map takes every detection of score 0.3 and more instead of 0.5, so that the objects the detector is
# unsure of, which Look Around's frames show most, can become map labels
# (benchmarks/results/table1_more_scenes/label_coverage.md). Reconciliation only, 3 seeds per row.
# Committed in benchmarks/results/table1_map_score/.
base: table1_more_scenes.yaml
columns: [reconciliation]
seeds: [0, 1, 2]
key_columns: [reconciliation]
jobs: 1   # run beside the training of compact_source_long.pt, which had the other core
label: {map_score_threshold: 0.3}   # the change (ignore regions from 0.1 up to it, as in the six-scene run)
