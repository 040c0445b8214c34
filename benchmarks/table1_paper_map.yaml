# Table I with the paper's map labels alone (no view-support filter, no floor clearance) and every frame
# fine-tuned on (table1_all_images with the map filters off). Committed in
# benchmarks/results/table1_paper_map/.
base: table1_all_images.yaml
label:                        # the paper's map: every instance kept, floor voxels included
  min_view_support: null
  floor_clearance: null
