# table1_long_detector_lr with 6 seeds of every row, Reconciliation and ground truth: the paper's key
# comparison with twice the seeds, because 3 seeds left it within the spread (Welch p 0.24 and 0.31).
# Seeds 0-2 are the cells of table1_long_detector_lr (hard-linked); seeds 3-5 are new explorations and
# cells (timings.json says what happened to the folder's data). Committed in
# benchmarks/results/table1_long_detector_seeds/; the current headline result.
base: table1_long_detector_lr.yaml
columns: [reconciliation, ground-truth]
seeds: [0, 1, 2, 3, 4, 5]
key_columns: [reconciliation, ground-truth]
