"""Labelling methods as objects: the :class:`LabelMethod` protocol, the bundled methods and their registry."""

from lookaround_cli.labeling.methods.base import (
    DetectionLabelMethod,
    DetectionMethod,
    FinetuneLosses,
    LabelMethod,
    MapLabelMethod,
    MapMethod,
)
from lookaround_cli.labeling.methods.registry import DEFAULT_METHOD, get_method, method_names, register, unregister

__all__ = ["DEFAULT_METHOD", "DetectionLabelMethod", "DetectionMethod", "FinetuneLosses", "LabelMethod", "MapLabelMethod",
           "MapMethod", "get_method", "method_names", "register", "unregister"]
