"""lookaround: a robot improves its own object detector without human labels."""

__version__ = "0.1.0"
