"""Imports between the packages of ``lookaround_cli`` point one way (issue 23): no cycle, nothing points up.

The imports are read from the source with ``ast`` (nothing is imported). Every import counts,
the lazy ones inside functions included; only those under ``if TYPE_CHECKING:`` do not (they
never run). The layering is the one of ``docs/architecture.md``.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "lookaround_cli"

#: Top to bottom: a unit (a subpackage, or a module directly in ``lookaround_cli/``; ``""`` is
#: ``lookaround_cli/__init__.py``) may import units of its own layer or below, never above.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("__main__",),
    ("cli",),
    ("bench",),
    ("labeling",),
    ("policy", "evaluation"),
    ("sim", "detection", "viz"),
    ("mapping",),
    ("io",),
    ("geometry",),
    ("core",),
    ("", "errors", "classes", "config_file", "config_override", "bundled"),
)

#: Known edges that still point up, each with its reason. An entry that no longer occurs fails
#: :func:`test_allowances_are_still_needed`: delete it then.
ALLOWED_UP: dict[tuple[str, str], str] = {}


def _module_name(path: Path) -> tuple[str, ...]:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return parts[:-1] if parts[-1] == "__init__" else parts


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _runtime_imports(tree: ast.AST) -> Iterable[ast.Import | ast.ImportFrom]:
    """Every import statement except those under ``if TYPE_CHECKING:``."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        for child in ast.iter_child_nodes(node):
            if isinstance(node, ast.If) and _is_type_checking(node.test) and child in node.body:
                continue
            stack.append(child)


def _targets(node: ast.Import | ast.ImportFrom, module: tuple[str, ...], is_package: bool) -> list[tuple[str, ...]]:
    """Absolute dotted names (as tuples) a statement imports; ``from X import name`` also yields ``X.name``."""
    if isinstance(node, ast.Import):
        return [tuple(a.name.split(".")) for a in node.names]
    if node.level:
        base = module if is_package else module[:-1]
        base = base[:len(base) - (node.level - 1)]
    else:
        base = ()
    mod = base + (tuple(node.module.split(".")) if node.module else ())
    return [mod] + [mod + (a.name,) for a in node.names]


def unit_of(name: tuple[str, ...]) -> str | None:
    """The layering unit of a dotted name inside ``lookaround_cli`` (None outside it)."""
    if not name or name[0] != "lookaround_cli":
        return None
    if len(name) == 1:
        return ""
    first = name[1]
    if (PKG / first).is_dir() or (PKG / f"{first}.py").is_file():
        return first
    return ""  # a name defined in lookaround_cli/__init__.py (``__version__``)


def package_edges() -> dict[tuple[str, str], set[str]]:
    """(importing unit, imported unit) -> the ``module -> target`` imports behind it."""
    edges: dict[tuple[str, str], set[str]] = {}
    for path in sorted(PKG.rglob("*.py")):
        module = _module_name(path)
        src = unit_of(module)
        assert src is not None
        for node in _runtime_imports(ast.parse(path.read_text(), str(path))):
            for target in _targets(node, module, path.name == "__init__.py"):
                dst = unit_of(target)
                if dst is None or dst == src:
                    continue
                if len(target) == 2 and target[1] not in {p.stem for p in PKG.iterdir()}:
                    dst = ""  # ``from lookaround_cli import __version__``
                edges.setdefault((src, dst), set()).add(f"{'.'.join(module)} -> {'.'.join(target)}")
    return edges


def cycles(edges: Iterable[tuple[str, str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan), each sorted."""
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def _rank() -> dict[str, int]:
    return {u: len(LAYERS) - k for k, layer in enumerate(LAYERS) for u in layer}


def _units() -> set[str]:
    out = {p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    out |= {p.stem for p in PKG.glob("*.py") if p.name != "__init__.py"}
    return out | {""}


def test_every_unit_has_a_layer():
    rank = _rank()
    missing = sorted(u for u in _units() if u not in rank)
    assert not missing, f"place these in LAYERS (and docs/architecture.md): {missing}"
    assert not [u for u in rank if u not in _units()], "LAYERS names a unit that no longer exists"


def test_no_cycle_between_packages():
    edges = [e for e in package_edges() if e not in ALLOWED_UP]
    found = cycles(edges)
    detail = {c: sorted(v) for c, v in package_edges().items() if c[0] in sum(found, []) and c[1] in sum(found, [])}
    assert not found, f"import cycles between packages: {found}\n{detail}"


def test_imports_point_down_the_layering():
    rank = _rank()
    up = {e: sorted(v) for e, v in package_edges().items() if rank[e[0]] < rank[e[1]] and e not in ALLOWED_UP}
    assert not up, "imports pointing up the layering (cli -> ... -> core):\n" + \
        "\n".join(f"{a} -> {b}: {v}" for (a, b), v in up.items())


def test_allowances_are_still_needed():
    edges = package_edges()
    stale = [e for e in ALLOWED_UP if e not in edges]
    assert not stale, f"these edges are gone: delete them from ALLOWED_UP: {stale}"


def test_the_walker_sees_lazy_imports_and_skips_type_checking_ones():
    edges = package_edges()
    # policy/runner.py imports sim.recorder inside run_online; core is used by sim and policy at module level.
    assert "lookaround_cli.policy.runner -> lookaround_cli.sim.recorder" in edges[("policy", "sim")]
    assert ("sim", "core") in edges and ("policy", "core") in edges and ("mapping", "core") in edges
    # geometry/consistency.py names io.dataset only for the type checker.
    assert ("geometry", "io") not in edges
    assert ("sim", "policy") not in edges and ("mapping", "detection") not in edges
    # The detection sources sit below evaluation and labeling (view_agreement imports them inside a function).
    assert "lookaround_cli.evaluation.view_agreement -> lookaround_cli.detection.sources" in edges[("evaluation", "detection")]
    assert ("evaluation", "labeling") not in edges


def test_cycle_finder_on_toy_graphs():
    assert cycles([("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")]) == [["a", "b", "c"]]
    assert cycles([("a", "b"), ("b", "c")]) == []
    assert cycles([("a", "b"), ("b", "a"), ("c", "d"), ("d", "c")]) == [["a", "b"], ["c", "d"]]
