"""The CLI options that mirror config fields (``cli/flags.py``) stay in step with the fields.

A renamed or removed field, a flag that no longer exists, an option default (or the default its help
states) that differs from the field's, or an undocumented field fails here. The same tables turn
the library's config keys into flags in CLI errors (checked at the end).
"""

from __future__ import annotations

import ast
import dataclasses
import re
from pathlib import Path
from typing import Any

import pytest
import typer

from lookaround_cli.cli.app import _register, app, main
from lookaround_cli.cli.flags import ARGUMENTS, FLAGS, SECTIONS, command_of, config_class, to_flags

#: flags that switch a default-True field off without a ``--no-`` name
INVERTING = {"--train-bn"}
#: commands whose unset options take a preset's value, not the field's default
PRESETS = {"bench table1"}


def _commands() -> dict[str, Any]:
    _register()
    out: dict[str, Any] = {}

    def walk(cmd: Any, path: list[str]) -> None:
        if hasattr(cmd, "commands"):
            for name, sub in cmd.commands.items():
                walk(sub, [*path, name])
        else:
            out[" ".join(path)] = cmd

    walk(typer.main.get_command(app), [])
    return out


COMMANDS = _commands()
ENTRIES = [(command, key, flag) for command, table in FLAGS.items() for key, flag in table.items()]


def _field(key: str) -> tuple[type, str, Any]:
    """(owning dataclass, field name, default) of a dotted key; a KeyError names what is missing."""
    section, *path = key.split(".")
    obj: Any = config_class(section)()
    for name in path:
        names = {f.name for f in dataclasses.fields(obj)}
        if name not in names:  # a field of a nested config the class lets be set at its top level
            for nested in getattr(type(obj), "OVERRIDE_FLAT", ()):
                if name in {f.name for f in dataclasses.fields(getattr(obj, nested))}:
                    obj = getattr(obj, nested)
                    break
            else:
                raise KeyError(f"{key}: {type(obj).__name__} has no field {name!r}")
        owner, value = type(obj), getattr(obj, name)
        obj = value
    return owner, path[-1], value


def _option(command: str, flag: str) -> Any:
    name = flag.split()[0]
    for p in COMMANDS[command].params:
        if name in (*getattr(p, "opts", ()), *getattr(p, "secondary_opts", ())):
            return p
    raise KeyError(f"`lookaround {command}` has no option {name}")


def _stated_default(help_text: str) -> str | None:
    """The default an option's help states: ``(paper: 10)``, ``(default 4)``, ``(2)``, ``sgd (paper)``."""
    for pattern in (r"\(paper(?:, [^:)]+)?: ([^;)]+)", r"\bdefault:? ([\w.+-]+)", r"\(([\d.e+-]+)\)",
                    r"(\w+) \((?:default|paper)\)"):
        m = re.search(pattern, help_text)
        if m:
            return m.group(1).strip()
    return None


def _same(stated: str, default: Any) -> bool | None:
    """Whether a stated default is the field's; None when the statement is no value (``all cores``)."""
    if isinstance(default, bool):
        return {"off": False, "on": True}.get(stated) == default if stated in ("off", "on") else None
    if isinstance(default, (int, float)):
        try:
            return float(stated) == float(default)
        except ValueError:
            return None
    return stated == str(default) if isinstance(default, str) else None


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_every_section_names_a_config_dataclass(section: str) -> None:
    cls = config_class(section)
    assert dataclasses.is_dataclass(cls) and cls.__name__ == SECTIONS[section].split(":")[1]


@pytest.mark.parametrize("command, key, flag", ENTRIES, ids=[f"{c}:{k}" for c, k, _ in ENTRIES])
def test_option_mirrors_its_field(command: str, key: str, flag: str) -> None:
    owner, name, default = _field(key)
    assert re.search(rf"\b{name}\b", owner.__doc__ or ""), f"{owner.__name__}.{name} is not in its docstring"
    opt = _option(command, flag)
    name0 = flag.split()[0]
    if isinstance(default, bool) and opt.is_flag and not opt.secondary_opts:
        inverted = name0.startswith("--no-") or name0 in INVERTING
        assert opt.default is False and default is inverted, (
            f"{name0} (default off) {'switches off' if inverted else 'switches on'} {key}, whose default is {default}")
        return
    if opt.default is not None:
        got = tuple(opt.default) if isinstance(opt.default, list) else opt.default
        want = str(default) if isinstance(got, str) and isinstance(default, Path) else default
        assert got == want, f"{name0} defaults to {got!r}, {key} to {default!r}"
        return
    stated = _stated_default(opt.help or "")
    if stated is not None:
        assert _same(stated, default) is not False, f"{name0}'s help says {stated!r}, {key} defaults to {default!r}"
    elif default not in (None, ()) and command not in PRESETS:
        pytest.fail(f"{name0} (unset: {key} = {default!r}) should say its default in its help, e.g. '(default {default})'")


ARGS = [(command, key, flag) for command, table in ARGUMENTS.items() if command != "*" for key, flag in table.items()]


@pytest.mark.parametrize("command, key, flag", ARGS, ids=[f"{c}:{k}" for c, k, _ in ARGS])
def test_argument_flags_exist(command: str, key: str, flag: str) -> None:
    assert key.startswith("`"), f"{key}: a config key belongs in FLAGS"
    _option(command, flag)


def test_the_drift_check_catches_a_renamed_field_and_a_changed_default() -> None:
    with pytest.raises(KeyError, match="no field 'voxel'"):
        _field("label.map.voxel")
    assert _field("finetune.soft_alpha")[1:] == ("soft_alpha", 0.7)  # a flat key reaches losses.soft_alpha
    assert _stated_default("Epochs (paper: 10).") == "10" and _same("10", 10) and _same("12", 10) is False
    assert _stated_default("Learning rate (paper, SGD: 1e-4).") == "1e-4" and _same("1e-4", 1e-4)
    assert _stated_default("fp32 (default) or bf16 autocast.") == "fp32" and _same("fp32", "bf16") is False
    assert _stated_default("Merge ... (our addition; default off = the paper's).") == "off" and _same("off", True) is False


def test_keys_become_flags_for_the_running_command() -> None:
    assert command_of(["--debug", "explore", "train", "--steps", "3"]) == "explore train"
    assert command_of(["label", "ds", "--method", "seal"]) == "label"
    msg = "explore.goal_interval must be at least 1, got 0"
    assert to_flags(msg, "explore train") == "--goal-interval must be at least 1, got 0"
    assert to_flags("a.b: lower finetune.lr.", "finetune") == "a.b: lower --lr."
    assert to_flags(msg, "label") == msg  # a key the command has no flag for stays a key


def _raised_texts(path: Path) -> list[tuple[int, str]]:
    """(line, literal text) of every ``raise SomethingError(...)`` message in a module."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call) and node.exc.args:
            parts = [n.value for n in ast.walk(node.exc.args[0]) if isinstance(n, ast.Constant) and isinstance(n.value, str)]
            out.append((node.lineno, "".join(parts)))
    return out


def test_library_errors_name_no_flags() -> None:
    """Outside ``cli/``, an error names config keys and arguments; a flag only inside a quoted
    command line it suggests (`` `lookaround detect ... --weights ...` ``)."""
    pkg = Path(__file__).resolve().parents[1] / "lookaround_cli"
    bad = []
    for path in sorted(pkg.rglob("*.py")):
        if "cli" in path.relative_to(pkg).parts[:1]:
            continue
        for line, text in _raised_texts(path):
            unquoted = re.sub(r"`[^`]*`", "", text)
            if re.search(r"(?<![\w-])--[a-z]", unquoted):
                bad.append(f"{path.relative_to(pkg)}:{line}: {text[:90]}")
    assert not bad, "library errors that name a flag (name the config key; cli/flags.py maps it):\n" + "\n".join(bad)


def test_cli_errors_name_flags_and_library_errors_name_keys(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from lookaround_cli.errors import InputError
    from lookaround_cli.policy.config import ExplorerConfig, PPOTrainConfig

    with pytest.raises(InputError, match="^explore.goal_interval must be at least 1, got 0$"):
        ExplorerConfig(goal_interval=0)
    with pytest.raises(InputError, match="^explore_train.vec must be dummy or subproc, got 'many'$"):
        PPOTrainConfig(vec="many")
    rc = main(["explore", "train", "--scenes", "source:1", "--out", str(tmp_path / "run"), "--vec", "many"])
    err = " ".join(capsys.readouterr().err.split())
    assert rc == 2 and "error: --vec must be dummy or subproc, got 'many'" in err
