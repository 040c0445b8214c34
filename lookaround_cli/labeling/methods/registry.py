"""The labelling methods by name: what ``LabelConfig.method`` and ``lookaround label --method`` accept.

A new method is one file in this folder (a :class:`~lookaround_cli.labeling.methods.base.MapMethod`
or :class:`~lookaround_cli.labeling.methods.base.DetectionMethod` subclass) plus one line in
:data:`_BUILTIN`; :func:`register` adds one at run time (plugins, tests). This module and the method
files import nothing heavy: the CLI reads the names for its help text at start-up.
"""

from __future__ import annotations

from lookaround_cli.errors import InputError
from lookaround_cli.labeling.methods.base import DetectionLabelMethod, LabelMethod, MapLabelMethod
from lookaround_cli.labeling.methods.reconciliation import Reconciliation
from lookaround_cli.labeling.methods.seal import Seal
from lookaround_cli.labeling.methods.self_training import SelfTraining

#: The bundled methods (ours first, then the paper's baselines).
_BUILTIN: tuple[LabelMethod, ...] = (
    Reconciliation(),
    Seal(),
    SelfTraining(),
)
_METHODS: dict[str, LabelMethod] = {m.name: m for m in _BUILTIN}
#: The default method.
DEFAULT_METHOD = "reconciliation"


def method_names() -> tuple[str, ...]:
    """Names of the registered methods (bundled ones first, in :data:`_BUILTIN` order)."""
    return tuple(_METHODS)


def get_method(name: str) -> LabelMethod:
    """The method registered as ``name``.

    Raises:
        InputError: no such method (the message lists the known ones).
    """
    try:
        return _METHODS[name]
    except (KeyError, TypeError):
        raise InputError(f"method must be one of {', '.join(_METHODS)}, got {name!r}") from None


def _check_kind(method: LabelMethod) -> None:
    """A map method must be a :class:`MapLabelMethod`, any other a :class:`DetectionLabelMethod`."""
    kind, hook = (MapLabelMethod, "annotate_projection") if method.uses_map else (DetectionLabelMethod, "annotate_detections")
    if not isinstance(method, kind):
        raise ValueError(f"labelling method {method.name!r} (uses_map={method.uses_map}) has no {hook}")


def register(method: LabelMethod, *, replace: bool = False) -> LabelMethod:
    """Add ``method`` under ``method.name`` (for plugins and tests; bundled methods go in :data:`_BUILTIN`).

    Args:
        method: the method object.
        replace: allow replacing a registered method of the same name.

    Returns:
        ``method``.

    Raises:
        ValueError: the name is taken (and not ``replace``) or empty, or the method lacks its kind's
            annotation hook (``annotate_projection`` for a map method, else ``annotate_detections``).
    """
    if not method.name:
        raise ValueError("a labelling method needs a name")
    _check_kind(method)
    if method.name in _METHODS and not replace:
        raise ValueError(f"a labelling method named {method.name!r} is already registered")
    _METHODS[method.name] = method
    return method


def unregister(name: str) -> None:
    """Remove a method added with :func:`register` (bundled ones stay)."""
    if any(m.name == name for m in _BUILTIN):
        raise ValueError(f"{name!r} is a bundled labelling method")
    _METHODS.pop(name, None)
