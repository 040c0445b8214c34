"""lookaround_cli.sim"""
