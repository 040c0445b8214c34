# table1_long_detector with the fine-tuning learning rate chosen on validation scenes for the stronger
# detector (benchmarks/results/table1_long_detector/finetune_sweep/lr.md: 1e-5 against 1e-4). The same
# explored frames (hard-linked), 3 seeds of every column for every row. Committed in
# benchmarks/results/table1_long_detector_lr/ (the run first had Reconciliation seed 0 only and was
# resumed as columns, seeds and key columns were added).
base: table1_long_detector.yaml
key_columns: [reconciliation, seal, self-training, ground-truth]
finetune: {lr: 0.00001}   # the change
