# benchmarks/table1_long_detector.yaml with the fine-tuning learning rate chosen on validation
# scenes for the stronger detector (benchmarks/results/table1_long_detector/finetune_sweep/lr.md:
# 1e-5 against the table's 1e-4). The same explored frames (hard-linked from
# benchmarks/results/table1_long_detector: every row's seeds 0-2, with their detections and
# labels), every column, 3 seeds of every column for every row. Committed in
# benchmarks/results/table1_long_detector_lr/ (`lookaround bench table1 --config
# benchmarks/table1_long_detector_lr.yaml --out benchmarks/results/table1_long_detector_lr`; the run
# first had Reconciliation seed 0 only and was resumed as columns, seeds and key columns were added).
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
columns: [self-training, seal, reconciliation, ground-truth]
seeds: [0, 1, 2]
key_rows: [Look Around, random goals, frontier]   # every row gets 3 seeds of the key columns
key_columns: [reconciliation, seal, self-training, ground-truth]
explore_detector: detector
finetune:
  optimizer: adamw
  lr: 0.00001   # the change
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
