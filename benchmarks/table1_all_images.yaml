# Table I fine-tuned on every collected frame, labelled or not (table1_no_ignore with
# finetune.skip_unlabelled false), 2 seeds. Committed in benchmarks/results/table1_all_images/.
base: table1_no_ignore.yaml
seeds: [0, 1]
finetune: {skip_unlabelled: false}   # as committed: every frame, labelled or not
