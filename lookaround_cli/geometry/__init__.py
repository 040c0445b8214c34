"""lookaround_cli.geometry"""
