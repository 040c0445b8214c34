# Ablation of table1_more_scenes (the same explored frames, hard-linked): ignore regions from every
# cached detection (score 0.05, the detector's output floor) instead of 0.1, so that fewer of the
# objects the labels miss train as background. Reconciliation only, 3 seeds per row. Committed in
# benchmarks/results/table1_ignore_all/ (resumable from its explorations alone).
base: table1_more_scenes.yaml
columns: [reconciliation]
seeds: [0, 1, 2]
key_columns: [reconciliation]
label: {ignore_score_threshold: 0.05}   # the change: every detection the labels do not cover is an ignore region
