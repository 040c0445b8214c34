"""Where the files that ship with lookaround live: the pretrained policies and the sample detector and scenes.

In a source checkout (or an editable install) they are the repository's ``policies/`` and
``data_samples/``. A wheel installs the same files as data files under ``PREFIX/share/lookaround/``
(``[tool.setuptools.data-files]`` in ``pyproject.toml``), so ``--policy lookaround`` and
``bench table1 --quick`` also work after a plain ``pip install``.
"""

from __future__ import annotations

import sys
from pathlib import Path

#: The source checkout that holds this package (``policies/``, ``data_samples/``).
CHECKOUT = Path(__file__).resolve().parents[1]
#: Where a wheel puts the bundled files (relative paths as in the checkout).
SHARE_SUBDIR = Path("share") / "lookaround"


def bundled_roots() -> list[Path]:
    """Folders that may hold the bundled files, in lookup order: the checkout, then the install prefixes.

    Returns:
        Existing folders; each holds paths such as ``policies/lookaround/policy.pt``.
    """
    roots = [CHECKOUT]
    for prefix in dict.fromkeys((sys.prefix, sys.base_prefix)):  # venv first, then the base interpreter
        roots.append(Path(prefix) / SHARE_SUBDIR)
    return [r for r in roots if (r / "policies").is_dir() or (r / "data_samples").is_dir()]


def find_bundled(relative: str | Path) -> Path | None:
    """The first bundled file or folder at ``relative`` (e.g. ``data_samples/detector/compact_source.pt``).

    Returns:
        Its path, or None when no root has it.
    """
    rel = Path(relative)
    if rel.is_absolute():
        return None
    for root in bundled_roots():
        if (root / rel).exists():
            return root / rel
    return None
