# Table I with the same 402 frames per row spread over six explore scenes instead of two
# (6 x 67 frames), every row with 5 seeds of the SEAL, Reconciliation and ground-truth cells: does
# a wider sample of scenes per row shrink the spread between seeds that decides the main table?
# (Run in steps: the key columns and seeds were appended, which resumes the run.) Committed in
# benchmarks/results/table1_more_scenes/ (`lookaround bench table1 --config
# benchmarks/table1_more_scenes.yaml`); otherwise the same recipe as benchmarks/table1.yaml.
# Keys are Table1Config fields (lookaround_cli/bench/config.py); anything left out keeps its default.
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
columns: [self-training, seal, reconciliation, ground-truth]
seeds: [0, 1, 2, 3, 4]
key_rows: [Look Around, random goals, frontier]   # every row gets 5 seeds of the key columns
key_columns: [reconciliation, ground-truth, seal]   # ground truth: is the ceiling seed-stable? SEAL: the same labels without soft targets and triplet loss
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
label:
  merge_codetected: true
  min_view_support: 0.2
