"""Function sizes (issue 23): no function over 100 lines in ``labeling/``, ``detection/engine.py`` and
``io/log_ingest.py``, so that each stage of labelling, training and ingest reads as one screen."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "lookaround_cli"
MAX_LINES = 100


def long_functions(path: Path, limit: int = MAX_LINES) -> list[str]:
    """``name (N lines, line L)`` of each function or method of ``path`` longer than ``limit`` lines
    (from its ``def`` line to its last line, nested functions counted in their parent too)."""
    tree = ast.parse(path.read_text(), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            n = (node.end_lineno or node.lineno) - node.lineno + 1
            if n > limit:
                out.append(f"{node.name} ({n} lines, line {node.lineno})")
    return out


def test_the_size_check_sees_a_long_method(tmp_path: Path) -> None:
    body = "\n".join(f"        x{i} = {i}" for i in range(MAX_LINES))  # def line + 100 = 101 lines
    (tmp_path / "m.py").write_text(f"def short():\n    return 1\n\n\nclass C:\n    def long(self):\n{body}\n")
    assert long_functions(tmp_path / "m.py") == [f"long ({MAX_LINES + 1} lines, line 6)"]
    assert long_functions(tmp_path / "m.py", MAX_LINES + 1) == []


@pytest.mark.parametrize("path", sorted(p.relative_to(PACKAGE).as_posix() for p in (PACKAGE / "labeling").rglob("*.py")))
def test_no_long_function_in_labeling(path: str) -> None:
    assert long_functions(PACKAGE / path) == []


# Split by other changes of the same issue (training in stages, ingest).
@pytest.mark.parametrize("path", ["detection/engine.py", "io/log_ingest.py"])
def test_no_long_function_in_training_and_ingest(path: str) -> None:
    assert long_functions(PACKAGE / path) == []
