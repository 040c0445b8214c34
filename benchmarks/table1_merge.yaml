# Table I with merged co-detected instances on the paper's map, every frame fine-tuned on
# (table1_paper_map with label.merge_codetected). Committed in benchmarks/results/table1_merge/.
base: table1_paper_map.yaml
label: {merge_codetected: true}   # our addition: merge touching instances that the same detections cover
