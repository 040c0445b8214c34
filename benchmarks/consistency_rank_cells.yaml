# The fine-tuned detectors of benchmarks/consistency_rank.py (over the --quick preset):
#   lookaround bench table1 --quick --config benchmarks/consistency_rank_cells.yaml --out /tmp/crank/table1
# the Look Around row, four columns, seeds 0-3: 16 cells (the committed result ran seeds 0-1 and 2-3
# as two folders of this config with `seeds: [0, 1]` and `seeds: [2, 3]`: the same cells)
test_scenes: [shifted:100, shifted:101]
test_views: 50
columns: [self-training, seal, reconciliation, ground-truth]
seeds: [0, 1, 2, 3]
key_rows: [Look Around]
key_columns: [self-training, seal, reconciliation, ground-truth]
jobs: 1
