# benchmarks/table1_long_detector_seeds.yaml (6 seeds, Reconciliation) labelled from synthetic
# detections instead of the detector's: the simulator's true masks with view-dependent class noise
# (`gt-noisy:SEED`, lookaround_cli/mapping/noise.py), the error model Disagreement Reconciliation is
# built for (some views confidently predict a wrong class; the others outvote them). The same
# explored frames (chosen online with the real detector's disagreement) and the same fine-tuning;
# a diagnosis, not a label-free method: it asks whether Look Around's frames serve the map labels
# better when the errors are of that kind. The explored logs, datasets, detections and test set are
# hard-linked from benchmarks/results/table1_long_detector_seeds (the labels are made again), so its
# ground-truth cells are this run's ceiling. Committed in benchmarks/results/table1_gt_noisy_labels/
# (`lookaround bench table1 --config benchmarks/table1_gt_noisy_labels.yaml --out
# benchmarks/results/table1_gt_noisy_labels`).
detector: data_samples/detector/compact_source_long.pt
# shifted:300-301 are the main table's explore scenes; 304-307 are new (302-303 and 110-111 are
# the validation scenes, 100-102 the test scenes)
explore_scenes: [shifted:300, shifted:301, shifted:304, shifted:305, shifted:306, shifted:307]
test_scenes: [shifted:100, shifted:101, shifted:102]
test_views: 60
steps_per_scene: 66           # every row collects 6 x 67 = 402 frames, as in the main table
width: 320
height: 240
rows:
  - {name: random goals, policy: random-goals, baseline: true}
  - {name: frontier, policy: frontier, baseline: true}
  # the bundled policy; its mean goal collapses towards the robot (policies/lookaround/README.md), so goals are sampled
  - {name: Look Around, policy: lookaround, stochastic: true}
columns: [reconciliation]
seeds: [0, 1, 2, 3, 4, 5]
key_rows: [Look Around, random goals, frontier]   # every row gets every seed
key_columns: [reconciliation]
explore_detector: detector
label_detections: gt-noisy   # the labels come from the true masks with view-dependent class noise
finetune:
  optimizer: adamw
  lr: 0.00001   # chosen on the validation scenes (table1_long_detector/finetune_sweep/lr.md)
  weight_decay: 0.0001
  epochs: 3
  batch_size: 8
  micro_batch: 4
  workers: 0
  threads: 1
  skip_unlabelled: true
  distill_weight: 1.0
jobs: 2
label:
  merge_codetected: true
  min_view_support: 0.2
