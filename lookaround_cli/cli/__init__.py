"""lookaround_cli.cli: the ``lookaround`` command: one thin module per command (``*_cmd.py``)."""
