# Table I with the same 402 frames per row spread over six explore scenes instead of two (6 x 67
# frames), every row with 5 seeds of the SEAL, Reconciliation and ground-truth cells: does a wider
# sample of scenes per row shrink the spread between seeds that decides the main table? (Run in
# steps: the key columns and seeds were appended, which resumes the run.) Committed in
# benchmarks/results/table1_more_scenes/.
base: table1.yaml
# shifted:300-301 are the main table's explore scenes; 304-307 are new (302-303 and 110-111 are the
# validation scenes, 100-102 the test scenes)
explore_scenes: [shifted:300, shifted:301, shifted:304, shifted:305, shifted:306, shifted:307]
steps_per_scene: 66           # every row collects 6 x 67 = 402 frames, as in the main table
seeds: [0, 1, 2, 3, 4]
key_rows: [Look Around, random goals, frontier]   # every row gets 5 seeds of the key columns
key_columns: [reconciliation, ground-truth, seal]   # ground truth: is the ceiling seed-stable? SEAL: the same labels without soft targets and triplet loss
