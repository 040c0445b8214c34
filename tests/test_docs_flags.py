"""The docs show only commands and flags that exist.

Every ``lookaround ...`` command line in the code blocks and inline code of README.md and docs/*.md
is resolved to its (sub)command, whose ``--help`` must run; every ``--flag`` on the line must appear
in that help. A page about one command (its title is ``lookaround COMMAND ...``) also has each
``--flag`` of its inline code checked against that command (or, for a group, its subcommands); on
other pages each inline ``--flag`` must be an option of some command or benchmark script.
``python -m benchmarks.NAME`` lines must name a module that exists, and relative links must point
at files (and headings) that exist.
"""

from __future__ import annotations

import re
import shlex
from functools import cache
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from lookaround_cli.cli.app import _register, app

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "benchmarks" / "README.md"]
FLAG = re.compile(r"(?<![\w-])--[a-z0-9][a-z0-9-]*")
FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)
INLINE = re.compile(r"(?<!`)`([^`\n]+)`(?!`)")
LINK = re.compile(r"\]\(([^)\s]+)\)")
#: global options of ``lookaround`` itself (before the command)
GLOBAL = ("--debug", "--version", "--help")


@cache
def _tree() -> typer.core.TyperGroup:
    _register()
    return typer.main.get_command(app)  # type: ignore[return-value]


@cache
def _help(path: tuple[str, ...]) -> str:
    """The ``--help`` text of ``lookaround PATH`` (wide, so that no option name is cut)."""
    res = CliRunner().invoke(app, [*path, "--help"], env={"COLUMNS": "300", "NO_COLOR": "1"}, terminal_width=300)
    assert res.exit_code == 0, f"`lookaround {' '.join(path)} --help` failed: {res.output[-500:]}"
    return res.output


def _resolve(words: list[str]) -> tuple[tuple[str, ...], list[str]]:
    """The command path a ``lookaround`` argument list names, and the rest of the words."""
    node, path = _tree(), []
    rest = [w for w in words if w not in GLOBAL or path]
    while rest and hasattr(node, "commands") and rest[0] in node.commands:
        node = node.commands[rest[0]]
        path.append(rest.pop(0))
    return tuple(path), rest


def _is_group(path: tuple[str, ...]) -> bool:
    node = _tree()
    for p in path:
        node = node.commands[p]
    return hasattr(node, "commands")


def _subcommands(path: tuple[str, ...]) -> list[tuple[str, ...]]:
    node = _tree()
    for p in path:
        node = node.commands[p]
    return [path + (c,) for c in getattr(node, "commands", {})] or [path]


def _command_lines(text: str) -> list[str]:
    """``lookaround ...`` invocations in fenced blocks (joined continuations, comments dropped) and
    in inline code."""
    out = []
    for block in FENCE.findall(text):
        for line in block.replace("\\\n", " ").splitlines():
            for part in re.split(r"&&|;|\|", line):
                part = re.sub(r"\s#.*$", "", part).strip().removeprefix("$ ")
                if part.startswith("lookaround "):
                    out.append(part)
    out += [m.strip() for m in INLINE.findall(text) if m.strip().startswith("lookaround ")]
    return out


def _words(line: str) -> list[str]:
    try:
        return shlex.split(line)[1:]
    except ValueError:  # an inline fragment such as `lookaround sim scene ... [--rooms N]`
        return line.split()[1:]


def _page_command(text: str) -> tuple[str, ...] | None:
    """The command a page documents, from a title like ``# `lookaround label DATASET ...` ``."""
    m = re.match(r"#\s+`lookaround ([^`]+)`", text)
    return _resolve(m.group(1).split())[0] if m else None


def _flags(words: list[str]) -> set[str]:
    return {f.split("=")[0] for w in words for f in FLAG.findall(w)} - set(GLOBAL)


def _missing(flags: set[str], paths: list[tuple[str, ...]]) -> set[str]:
    known = set().union(*(set(FLAG.findall(_help(p))) for p in paths))
    return flags - known


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_documented_commands_and_flags_exist(page: Path) -> None:
    text = page.read_text()
    problems = []
    for line in _command_lines(text):
        words = _words(line)
        path, rest = _resolve(words)
        if not path:
            # `lookaround --version`, `lookaround --debug COMMAND ...`: global options, a placeholder
            if rest and not rest[0].isupper():
                problems.append(f"{line!r}: names no lookaround command")
            for flag in sorted({w for w in words if w.startswith("--")} - set(FLAG.findall(_help(())))):
                problems.append(f"{line!r}: `lookaround` has no {flag}")
            continue
        scope = _subcommands(path) if _is_group(path) else [path]
        for flag in sorted(_missing(_flags(rest), scope)):
            problems.append(f"{line!r}: `lookaround {' '.join(path)}` has no {flag}")
    cmd = _page_command(text)
    if cmd:
        scope = _subcommands(cmd) if _is_group(cmd) else [cmd]
        # flags of other commands named in the same inline span are checked above
        spans = [s for s in INLINE.findall(text)
                 if not s.strip().startswith(("lookaround ", "python ", ".venv/", "benchmarks/"))]
        others = {w for s in spans for w in s.split() if w in _tree().commands and (w,) != cmd[:1]}
        extra = [(o,) for o in others]
        extra = [p for o in extra for p in (_subcommands(o) if _is_group(o) else [o])]
        for flag in sorted(_missing(_flags(spans), scope + extra)):
            problems.append(f"inline `{flag}` on the `lookaround {' '.join(cmd)}` page: no such option")
    else:  # a page about several commands: each inline flag is an option of one of them, or of a benchmark script
        spans = [s for s in INLINE.findall(text) if not s.strip().startswith(("lookaround ", "python ", ".venv/", "benchmarks/"))]
        for flag in sorted(_missing(_flags(spans), _all_commands()) - _benchmark_flags()):
            problems.append(f"inline `{flag}`: no lookaround command or benchmark script has it")
    assert not problems, f"{page.relative_to(ROOT)}:\n" + "\n".join(problems)


@cache
def _benchmark_flags() -> set[str]:
    """The options the benchmark scripts declare (read from their argparse calls, not imported)."""
    src = "".join(p.read_text() for p in (ROOT / "benchmarks").glob("*.py"))
    return set(re.findall(r"add_argument\(\s*[\"'](--[a-z0-9][a-z0-9-]*)", src))


@cache
def _all_commands() -> list[tuple[str, ...]]:
    out, todo = [], [()]
    while todo:
        path = todo.pop()
        out.append(path)
        if _is_group(path):
            todo += [p for p in _subcommands(path) if p != path]
    return out


def _anchors(page: Path) -> set[str]:
    """GitHub's anchors of a page's headings (lower case, punctuation dropped, spaces to dashes)."""
    heads = re.findall(r"^#+\s+(.*?)\s*$", FENCE.sub("", page.read_text()), re.M)
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in heads}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_documented_benchmarks_and_links_exist(page: Path) -> None:
    text = page.read_text()
    problems = []
    for name in re.findall(r"python -m benchmarks\.([a-z]\w*)", text):
        if not (ROOT / "benchmarks" / f"{name}.py").is_file():
            problems.append(f"python -m benchmarks.{name}: no benchmarks/{name}.py")
    for target in LINK.findall(text):
        if re.match(r"[a-z]+:", target):
            continue
        path, _, anchor = target.partition("#")
        dest = page.parent / path if path else page
        if not dest.exists():
            problems.append(f"link to {target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            problems.append(f"link to {target}: {dest.name} has no heading with that anchor")
    assert not problems, f"{page.relative_to(ROOT)}:\n" + "\n".join(problems)


def test_the_checker_finds_a_missing_flag() -> None:
    """The check above can fail: an invented flag and command are reported."""
    path, rest = _resolve(_words("lookaround label ds --detections x --no-such-flag"))
    assert path == ("label",) and _missing(_flags(rest), [path]) == {"--no-such-flag"}
    assert _resolve(_words("lookaround frobnicate --x")) == ((), ["frobnicate", "--x"])
    assert _resolve(_words("lookaround --debug explore run --scene s")) == (("explore", "run"), ["--scene", "s"])
    assert _missing({"--stride"}, [("ingest",)]) == set()


def test_the_benchmarks_index_lists_every_result_and_script() -> None:
    """benchmarks/README.md names every committed result, config and script of benchmarks/."""
    bench = ROOT / "benchmarks"
    index = (bench / "README.md").read_text()
    names = [p.name.split(".")[0] for p in (bench / "results").iterdir() if not p.name.startswith(".")]
    names += [p.stem for p in bench.glob("*.py") if p.stem not in ("__init__", "common")]
    names += [p.name for p in bench.glob("*.yaml")]
    missing = sorted(n for n in set(names) if n not in index)
    assert not missing, f"benchmarks/README.md does not index: {', '.join(missing)}"
