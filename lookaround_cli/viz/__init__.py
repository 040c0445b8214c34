"""lookaround_cli.viz: pictures: PNG overlays, maps, PLY export, optional rerun recordings."""
