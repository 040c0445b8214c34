"""lookaround_cli.viz"""
