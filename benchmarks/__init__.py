"""Benchmarks and experiment scripts: run each as ``python -m benchmarks.NAME`` from the repository root.

The index of every experiment and committed result is ``benchmarks/README.md``; code they share is
in :mod:`benchmarks.common`.
"""
