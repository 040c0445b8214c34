"""Config files for commands: TOML or JSON, keys named like the dataclass fields / CLI options."""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path
from typing import Any, TypeVar

from lookaround_cli.errors import InputError

T = TypeVar("T")


def load_config_file(path: Path | str | None, section: str | None = None) -> dict[str, Any]:
    """Read a TOML (``.toml``) or JSON file; return the ``[section]`` table if it has one, else the top level.

    Keys may use dashes or underscores (``sync-tolerance-ms`` == ``sync_tolerance_ms``).
    """
    if path is None:
        return {}
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise InputError(f"{path}: cannot read config file ({e.strerror})") from None
    try:
        data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"{path}: invalid {'TOML' if path.suffix == '.toml' else 'JSON'} ({e})") from None
    if section and isinstance(data.get(section), dict):
        data = data[section]
    return {k.replace("-", "_"): v for k, v in data.items()}


def apply_to_dataclass(obj: T, values: dict[str, Any], where: str) -> T:
    """Return a copy of dataclass ``obj`` with ``values`` set; unknown keys raise InputError."""
    names = {f.name for f in dataclasses.fields(obj)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - names)
    if unknown:
        raise InputError(f"{where}: unknown option(s) {', '.join(unknown)} (known: {', '.join(sorted(names))})")
    return dataclasses.replace(obj, **values)  # type: ignore[type-var]


def to_jsonable(obj: Any) -> Any:
    """Dataclasses/Paths/tuples -> JSON-friendly values (for recording resolved configs)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj
