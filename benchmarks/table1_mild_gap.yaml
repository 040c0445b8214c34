# Table I in a milder domain gap: the `mild` family (source-style scenes under target-style light,
# camera and sensor noise), where the off-the-shelf detector keeps about three quarters of its source
# mAP@50 instead of half (benchmarks/results/domain_gap.md). Otherwise benchmarks/table1.yaml without
# the SEAL column (to fit the machine's time). Committed in benchmarks/results/table1_mild_gap/.
base: table1.yaml
explore_scenes: [mild:300, mild:301]
test_scenes: [mild:100, mild:101, mild:102]
columns: [self-training, reconciliation, ground-truth]
key_columns: [reconciliation, self-training]   # the first one picks the best baseline row
