"""lookaround_cli.io: log readers, the canonical dataset, COCO helpers, atomic writes."""
