# Table I in a milder domain gap, committed in benchmarks/results/table1_mild_gap/
# (`lookaround bench table1 --config benchmarks/table1_mild_gap.yaml --out benchmarks/results/table1_mild_gap`):
# the `mild` family (source-style scenes under target-style light, camera and sensor noise), where
# the off-the-shelf detector keeps about three quarters of its source mAP@50 instead of half
# (benchmarks/results/domain_gap.md). Otherwise benchmarks/table1.yaml without the SEAL column (to
# fit the machine's time). Keys are Table1Config fields (lookaround_cli/bench/config.py).
detector: data_samples/detector/compact_source.pt
explore_scenes: [mild:300, mild:301]
test_scenes: [mild:100, mild:101, mild:102]
test_views: 60
steps_per_scene: 200          # every row collects 2 x 201 frames
width: 320
height: 240
rows:
  - {name: random goals, policy: random-goals, baseline: true}
  - {name: frontier, policy: frontier, baseline: true}
  - {name: Look Around, policy: lookaround, stochastic: true}
columns: [self-training, reconciliation, ground-truth]
seeds: [0, 1, 2]
key_rows: [Look Around, best-baseline]
key_columns: [reconciliation, self-training]   # the first one picks the best baseline row
explore_detector: detector
finetune:
  optimizer: adamw
  lr: 0.0001
  weight_decay: 0.0001
  epochs: 3
  batch_size: 8
  micro_batch: 4
  workers: 0
  threads: 1
  skip_unlabelled: true
  distill_weight: 1.0
jobs: 2
label:                        # the main table's settings (chosen on shifted validation scenes)
  merge_codetected: true
  min_view_support: 0.2
