# benchmarks/table1_long_detector_lr.yaml with 6 seeds of every row, Reconciliation and ground truth: the
# paper's key comparison (Look Around + Reconciliation against random goals and frontier with
# Reconciliation) with twice the seeds, because 3 seeds left it within the spread (Welch p 0.24 and
# 0.31). The cells of seeds 0-2 are those of benchmarks/results/table1_long_detector_lr (hard-linked,
# the same explored frames and labels); seeds 3-5 are new explorations and cells (timings.json says
# what happened to the folder's data). Committed in benchmarks/results/table1_long_detector_seeds/
# (`lookaround bench table1 --config benchmarks/table1_long_detector_seeds.yaml --out
# benchmarks/results/table1_long_detector_seeds`).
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
columns: [reconciliation, ground-truth]
seeds: [0, 1, 2, 3, 4, 5]
key_rows: [Look Around, random goals, frontier]   # every row gets every seed
key_columns: [reconciliation, ground-truth]
explore_detector: detector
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
