# Table I without ignore regions and without distillation (table1_no_distill with
# label.ignore_score_threshold null). Committed in benchmarks/results/table1_no_ignore/.
base: table1_no_distill.yaml
label: {ignore_score_threshold: null}   # as committed: before the ignore regions
