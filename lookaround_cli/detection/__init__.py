"""lookaround_cli.detection"""
