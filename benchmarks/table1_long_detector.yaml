# table1_more_scenes (the same six explore scenes, 402 frames per row, test set and recipe) with a
# stronger off-the-shelf detector: compact_source_long.pt, the same compact detector trained 5 more
# epochs on the same source-style data (data_samples/detector/make_compact_long.sh). Every row gets 3
# seeds of Reconciliation (the other columns: seed 0). Committed in benchmarks/results/table1_long_detector/.
base: table1_more_scenes.yaml
detector: data_samples/detector/compact_source_long.pt
seeds: [0, 1, 2]
key_columns: [reconciliation]
