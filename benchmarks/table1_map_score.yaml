# Ablation of benchmarks/table1_more_scenes.yaml (the same explore scenes, start poses, noise seeds
# and frames): the map takes every detection of score 0.3 and more instead of 0.5, so that the
# objects the detector is unsure of, which Look Around's frames show most, can become map labels
# (benchmarks/results/table1_more_scenes/label_coverage.md). Reconciliation only, 3 seeds per row.
# Committed in benchmarks/results/table1_map_score/ (`lookaround bench table1 --config
# benchmarks/table1_map_score.yaml --out benchmarks/results/table1_map_score`).
detector: data_samples/detector/compact_source.pt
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
seeds: [0, 1, 2]
key_rows: [Look Around, random goals, frontier]   # every row gets 3 seeds
key_columns: [reconciliation]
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
jobs: 1   # run beside the training of compact_source_long.pt, which had the other core
label:
  merge_codetected: true
  min_view_support: 0.2
  map_score_threshold: 0.3   # the change (ignore regions from 0.1 up to it, as in the six-scene run)
