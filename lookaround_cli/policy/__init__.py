"""lookaround_cli.policy"""
