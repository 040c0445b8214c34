"""lookaround_cli.cli"""
