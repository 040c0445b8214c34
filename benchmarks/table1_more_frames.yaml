# Table I with twice the explored frames per row (4 explore scenes: 804 frames), two rows and the
# Reconciliation and ground-truth columns, with the LabelConfig defaults of the time
# (table1_strict_support). Committed in benchmarks/results/table1_more_frames/.
base: table1_strict_support.yaml
explore_scenes: [shifted:300, shifted:301, shifted:302, shifted:303]   # 4 x 201 frames per row
rows:
  - {name: random goals, policy: random-goals, baseline: true}
  - {name: Look Around, policy: lookaround, stochastic: true}
columns: [reconciliation, ground-truth]
key_columns: [reconciliation]
