# Table I without background distillation (finetune.distill_weight 0), committed in
# benchmarks/results/table1_no_distill/ (`lookaround bench table1 --config benchmarks/table1_no_distill.yaml`);
# otherwise the same as benchmarks/table1.yaml. Keys are Table1Config fields (lookaround_cli/bench/config.py); anything
# left out keeps its default. Scaled for a 2-core CPU machine: 320x240 frames, the compact detector,
# two explored scenes per policy; the paper used 640x640, ResNet50-FPN and 7,500 frames per policy.
detector: data_samples/detector/compact_source.pt
# scenes of the `shifted` family the robot explores (the detector never saw that family;
# benchmarks/results/domain_gap.md says why not the `target` family)
explore_scenes: [shifted:300, shifted:301]
# other `shifted` scenes, never explored: random viewpoints with varied headings, ground truth
test_scenes: [shifted:100, shifted:101, shifted:102]
test_views: 60
steps_per_scene: 200          # every row collects 2 x 201 frames
width: 320
height: 240
rows:
  - {name: random goals, policy: random-goals, baseline: true}
  - {name: frontier, policy: frontier, baseline: true}
  # the bundled policy; its mean goal collapses towards the robot (policies/lookaround/README.md), so goals are sampled
  - {name: Look Around, policy: lookaround, stochastic: true}
columns: [self-training, seal, reconciliation, ground-truth]
seeds: [0, 1, 2]
key_rows: [Look Around, best-baseline]
key_columns: [reconciliation]
explore_detector: detector    # the off-the-shelf detector builds the robot's online map, as on a real robot
finetune:                     # the same recipe for every cell (TrainConfig keys)
  optimizer: adamw
  lr: 0.0001
  weight_decay: 0.0001
  epochs: 3
  batch_size: 8
  micro_batch: 4
  workers: 0
  threads: 1
  skip_unlabelled: true      # frames without a label are mostly missed objects, not negatives (README)
  distill_weight: 0.0        # as committed: no background distillation
jobs: 2
label: {}                       # as committed: the LabelConfig defaults (separate instances, view support 0.3)
