"""lookaround_cli.mapping"""
