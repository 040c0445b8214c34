"""One way to change a config: :func:`override` applies a mapping of keys (a config file's table, a
command's options) to a frozen config dataclass.

Every command and config file goes through it, so they share the same rules:

- keys may use dashes or underscores (``depth-tolerance`` == ``depth_tolerance``);
- a key naming a nested dataclass field takes a table, merged into the current nested value
  (``{"map": {"voxel_size": 0.1}}`` keeps the other map settings); a config may also let the
  fields of some nested configs be given at its top level (``flat``, e.g. the fine-tuning config's
  ``soft_alpha`` for ``losses.soft_alpha``);
- values are checked against the field's annotation (a number for a ``float``, a list of strings
  for a ``tuple[str, ...]``...); lists become tuples and strings become paths where the field says
  so, and nothing else is converted (``min_area = 50`` stays the integer 50);
- an unknown key is an error that names the key and the valid ones;
- the config's own checks (``__post_init__``) run on the result; a ``ValueError`` or ``TypeError``
  they raise becomes an :class:`~lookaround_cli.errors.InputError` naming ``where``.

Errors name config keys (``map.voxel_size``), never command-line flags: the CLI maps keys to its
flags (:mod:`lookaround_cli.cli.flags`).
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from lookaround_cli.errors import InputError

C = TypeVar("C")


def override(config: C, values: Mapping[str, Any], where: str = "config", flat: tuple[str, ...] | None = None) -> C:
    """A copy of dataclass ``config`` with ``values`` set.

    Args:
        config: a dataclass instance (frozen or not); it is not changed.
        values: keys (dashes or underscores) to values; a nested dataclass field takes a mapping
            (merged into its current value) or an instance of its type.
        where: what the values came from (a file name, ``"options"``), the start of every error.
        flat: names of nested dataclass fields whose own fields may also be given at the top level
            (a top-level field of the same name wins). None: the config class's ``OVERRIDE_FLAT``
            class variable where it has one (the fine-tuning config's ``("losses", "augment")``),
            else none.

    Returns:
        The new config (``config`` itself when ``values`` is empty).

    Raises:
        InputError: an unknown key (the message names it and the known ones), a value of the wrong
            type, or a value the config's own checks refuse.
    """
    if not values:
        return config
    if flat is None:
        flat = tuple(getattr(type(config), "OVERRIDE_FLAT", ()))
    return _override(config, values, where, flat, prefix="")


def _override(config: Any, values: Mapping[str, Any], where: str, flat: tuple[str, ...], prefix: str) -> Any:
    cls: type = type(config)
    hints = _field_types(cls)
    nested: dict[str, dict[str, Any]] = {name: {} for name in flat}
    flat_owner = {sub: name for name in flat for sub in _field_types(hints[name])}
    changes: dict[str, Any] = {}
    unknown = []
    for raw, value in values.items():
        key = str(raw).replace("-", "_")
        if key in flat and isinstance(value, Mapping):
            nested[key].update({str(k).replace("-", "_"): v for k, v in value.items()})
        elif key in hints:
            changes[key] = value
        elif key in flat_owner:
            nested[flat_owner[key]][key] = value
        else:
            unknown.append(prefix + key)
    if unknown:
        known = sorted({*hints, *flat_owner})
        scope = f" in {prefix[:-1]}" if prefix else ""
        raise InputError(f"{where}: unknown option(s) {', '.join(sorted(unknown))} (known{scope}: {', '.join(known)})")
    for name, sub in nested.items():
        if sub and name in changes:  # both a whole nested config and some of its fields
            changes[name] = _coerce(getattr(config, name), changes[name], hints[name], where, prefix + name)
        if sub:
            changes[name] = {**_as_fields(changes.get(name)), **sub}
    checked = {k: _coerce(getattr(config, k), v, hints[k], where, prefix + k) for k, v in changes.items()}
    try:
        return dataclasses.replace(config, **checked)
    except (ValueError, TypeError) as e:
        raise InputError(f"{where}: {prefix[:-1] + ': ' if prefix else ''}{e}") from None


def _as_fields(obj: Any) -> dict[str, Any]:
    """The init fields of dataclass ``obj`` as a dict (shallow; empty for None)."""
    if obj is None:
        return {}
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init}


@functools.lru_cache(maxsize=None)
def _field_types(cls: type) -> dict[str, Any]:
    """Field name -> resolved annotation of dataclass ``cls`` (init fields only; ``Any`` where an
    annotation cannot be resolved at run time)."""
    try:
        hints = typing.get_type_hints(cls)
    except (NameError, TypeError):  # an annotation naming a type imported for type checking only
        hints = {}
    return {f.name: hints.get(f.name, Any) for f in dataclasses.fields(cls) if f.init}


def _coerce(current: Any, value: Any, tp: Any, where: str, key: str) -> Any:
    """``value`` checked against annotation ``tp`` (and converted where the annotation says so)."""
    if tp is Any:
        return value
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        errors = []
        for a in options:
            try:
                return _coerce(current, value, a, where, key)
            except InputError as e:
                errors.append(e)
        if len(options) == 1 and dataclasses.is_dataclass(options[0]):
            raise errors[0]  # names the nested key at fault
        raise _wrong(where, key, tp, value)
    if origin is typing.Literal:
        # membership is the config's own check (its message lists the choices); here only the type
        if not any(isinstance(value, type(a)) for a in args):
            raise _wrong(where, key, tp, value)
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):
            return value
        if isinstance(value, Mapping):
            base = current if isinstance(current, tp) else tp()
            return _override(base, value, where, (), prefix=key + ".")
        raise _wrong(where, key, tp, value)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise _wrong(where, key, tp, value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(None, v, args[0], where, f"{key}[{i}]") for i, v in enumerate(value))
        if args and len(args) != len(value):
            raise _wrong(where, key, tp, value)
        return tuple(_coerce(None, v, a, where, f"{key}[{i}]") for i, (v, a) in enumerate(zip(args, value))) if args else tuple(value)
    if origin in (list, dict) or tp in (list, dict):
        if not isinstance(value, origin or tp):
            raise _wrong(where, key, tp, value)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise _wrong(where, key, tp, value)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _wrong(where, key, tp, value)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _wrong(where, key, tp, value)
        return value
    if tp is Path:
        if isinstance(value, (str, Path)):
            return Path(value)
        raise _wrong(where, key, tp, value)
    if isinstance(tp, type) and not isinstance(value, tp):
        raise _wrong(where, key, tp, value)
    return value


_NAMES = {bool: "true or false", int: "an integer", float: "a number", str: "a string", Path: "a path"}


def _describe(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        parts = [_describe(a) for a in typing.get_args(tp) if a is not type(None)]
        return " or ".join(parts) + (" or null" if type(None) in typing.get_args(tp) else "")
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin is tuple or origin is list or tp in (tuple, list):
        args = typing.get_args(tp)
        return f"a list of {_describe(args[0]).removeprefix('a ').removeprefix('an ')}s" if args and len(args) == 2 and args[1] is Ellipsis else "a list"
    if origin is dict or tp is dict or (dataclasses.is_dataclass(tp) and isinstance(tp, type)):
        return "a table"
    return _NAMES.get(tp, getattr(tp, "__name__", str(tp)))


def _wrong(where: str, key: str, tp: Any, value: Any) -> InputError:
    return InputError(f"{where}: {key} must be {_describe(tp)}, got {value!r}")


__all__ = ["override"]
