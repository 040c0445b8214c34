# table1_long_detector_seeds (seeds 0-2, Reconciliation) with the map labels filtered by their own
# confidence: instances whose consistent probability of their class is below 0.7 become ignore regions
# (`lookaround label --min-label-score`). A check of one idea, not a tuned setting: 0.7 comes from that
# run's label_coverage.md (read from the explored frames' ground truth, which no label-free cell
# sees). Explored data hard-linked from that run; the labels are made again. Committed in
# benchmarks/results/table1_label_score/.
base: table1_long_detector_seeds.yaml
columns: [reconciliation]
seeds: [0, 1, 2]
key_columns: [reconciliation]
label: {min_label_score: 0.7}   # instances below: ignore regions instead of labels
