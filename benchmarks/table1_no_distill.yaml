# Table I without background distillation, with the LabelConfig defaults (table1_strict_support),
# Reconciliation the only key column. Committed in benchmarks/results/table1_no_distill/.
base: table1_strict_support.yaml
key_columns: [reconciliation]
finetune: {distill_weight: 0.0}   # as committed: no background distillation
