"""Config files for commands: TOML, YAML or JSON, keys named like the dataclass fields / CLI options.

:func:`load_config_file` reads one into a plain dict; :func:`lookaround_cli.config_override.override`
applies it to a config dataclass.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path
from typing import Any

from lookaround_cli.errors import InputError

def load_config_file(path: Path | str | None, section: str | None = None) -> dict[str, Any]:
    """Read a TOML (``.toml``), YAML (``.yaml``/``.yml``) or JSON file; return the ``[section]`` table if it has
    one, else the top level.

    Keys may use dashes or underscores (``sync-tolerance-ms`` == ``sync_tolerance_ms``).
    """
    if path is None:
        return {}
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise InputError(f"{path}: cannot read config file ({e.strerror})") from None
    kind = {".toml": "TOML", ".yaml": "YAML", ".yml": "YAML"}.get(path.suffix.lower(), "JSON")
    try:
        if kind == "TOML":
            data = tomllib.loads(text)
        elif kind == "YAML":
            import yaml

            data = yaml.safe_load(text) or {}
        else:
            data = json.loads(text)
    except Exception as e:  # TOMLDecodeError, yaml.YAMLError, JSONDecodeError
        raise InputError(f"{path}: invalid {kind} ({' '.join(str(e).split())})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: the top level must be a table of options, got {type(data).__name__}")
    if section and isinstance(data.get(section), dict):
        data = data[section]
    return {k.replace("-", "_"): v for k, v in data.items()}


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
