"""Labelling methods as objects: the :class:`LabelMethod` protocol, the bundled methods and their registry."""

from lookaround_cli.labeling.methods.base import DetectionMethod, FinetuneLosses, LabelMethod, MapMethod
from lookaround_cli.labeling.methods.registry import DEFAULT_METHOD, get_method, method_names, register, unregister

__all__ = ["DEFAULT_METHOD", "DetectionMethod", "FinetuneLosses", "LabelMethod", "MapMethod", "get_method",
           "method_names", "register", "unregister"]
