"""lookaround_cli.io"""
