"""lookaround_cli.labeling"""
