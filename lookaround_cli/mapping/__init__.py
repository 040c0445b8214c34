"""lookaround_cli.mapping: the semantic voxel map, 3D instances, disagreement and top-down maps."""
