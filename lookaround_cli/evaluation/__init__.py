"""lookaround_cli.evaluation"""
