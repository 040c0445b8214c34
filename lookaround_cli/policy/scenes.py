"""Scene arguments of ``explore``: scene folders or generator specs like ``source:1-8``.

A spec is ``STYLE:SEED``, ``STYLE:FIRST-LAST`` (inclusive) or ``STYLE:A,B,C`` with a style of the
apartment generator (``source``, ``target``, ``plain``, ``viewdep-target``... any registered style); an optional ``@ROOMS`` suffix fixes the
number of rooms (``plain:3@2``). Anything else must be a scene folder. Generated scenes are kept
in memory per process (same seed and style = same scene), and in ``cache_dir`` when given.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lookaround_cli.errors import InputError

_SPEC = re.compile(r"^(?P<style>[a-z][a-z0-9-]*):(?P<seeds>[0-9,\-]+)(?:@(?P<rooms>[0-9]+))?$")
_MEMO: dict[str, Any] = {}


@dataclass(frozen=True)
class SceneRef:
    """One scene: a folder, or a generator style + seed (+ rooms).

    Attributes:
        key: stable name (``source:3``, ``plain:3@2`` or the folder path).
        path: scene folder (None for generated ones).
        style, seed, rooms: generator arguments.
    """

    key: str
    path: Path | None = None
    style: str | None = None
    seed: int | None = None
    rooms: int | None = None

    def load(self, cache_dir: Path | None = None) -> Any:
        """The :class:`~lookaround_cli.sim.scene.Scene` (generated, loaded or memoised)."""
        if self.key in _MEMO:
            return _MEMO[self.key]
        from lookaround_cli.sim.scene import Scene

        if self.path is not None:
            scene = Scene.load(self.path)
        else:
            folder = None if cache_dir is None else Path(cache_dir) / self.key.replace(":", "-").replace("@", "r")
            if folder is not None and (folder / "scene.json").is_file():
                scene = Scene.load(folder)
            else:
                from lookaround_cli.sim.generator import GeneratorConfig, generate_apartment

                scene = generate_apartment(int(self.seed or 0), str(self.style),
                                           GeneratorConfig(rooms=self.rooms, require_all_classes=self.rooms is None))
                if folder is not None:
                    scene.save(folder, overwrite=True)
        _MEMO[self.key] = scene
        return scene


def _seeds(text: str, spec: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        if not part:
            continue
        if "-" in part:
            a, b = part.split("-", 1)
            if not a.isdigit() or not b.isdigit() or int(b) < int(a):
                raise InputError(f"scene spec {spec!r}: bad seed range {part!r} (use FIRST-LAST)")
            out += list(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    if not out:
        raise InputError(f"scene spec {spec!r}: no seeds")
    return out


def parse_scenes(specs: list[str]) -> list[SceneRef]:
    """Scene references from CLI values.

    Raises:
        InputError: a value that is neither a scene folder nor a valid spec.
    """
    from lookaround_cli.sim.styles import get_style

    refs: list[SceneRef] = []
    for spec in specs:
        p = Path(spec)
        if (p / "scene.json").is_file() or p.name == "scene.json" and p.is_file():
            refs.append(SceneRef(str(p), path=p))
            continue
        m = _SPEC.match(spec)
        if not m:
            raise InputError(f"`scenes` {spec}: not a scene folder (no scene.json) nor a spec like source:1-8")
        style = m.group("style")
        get_style(style)  # raises on unknown styles
        rooms = int(m.group("rooms")) if m.group("rooms") else None
        for s in _seeds(m.group("seeds"), spec):
            key = f"{style}:{s}" + (f"@{rooms}" if rooms else "")
            refs.append(SceneRef(key, style=style, seed=s, rooms=rooms))
    if not refs:
        raise InputError("no scenes given")
    return refs
