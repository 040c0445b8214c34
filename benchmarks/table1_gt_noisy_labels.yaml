# table1_long_detector_seeds (6 seeds, Reconciliation) labelled from synthetic detections instead of
# the detector's: the simulator's true masks with view-dependent class noise (`gt-noisy:SEED`,
# lookaround_cli/mapping/noise.py), the error model Disagreement Reconciliation is built for. A
# diagnosis, not a label-free method: do Look Around's frames serve the map labels better when the
# errors are of that kind? Explored data hard-linked from that run (its ground-truth cells are this
# run's ceiling); the labels are made again. Committed in benchmarks/results/table1_gt_noisy_labels/.
base: table1_long_detector_seeds.yaml
columns: [reconciliation]
key_columns: [reconciliation]
label_detections: gt-noisy   # the labels come from the true masks with view-dependent class noise
