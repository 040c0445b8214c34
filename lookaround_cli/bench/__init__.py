"""Experiments that run the whole pipeline: the paper's Table I (`lookaround bench table1`)."""
