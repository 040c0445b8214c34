# Table I with the LabelConfig defaults for the map labels (same-class instances kept apart, view
# support 0.3): the main table before its label settings (merged co-detected instances, view support
# 0.2). Committed in benchmarks/results/table1_strict_support/.
base: table1.yaml
unset: [label.merge_codetected, label.min_view_support]   # as committed: the LabelConfig defaults
