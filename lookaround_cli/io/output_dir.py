"""The output-folder rule shared by every command that writes a folder (``--out``/``--overwrite``).

Two checks, both before any work starts:

* **Never write over an input.** An output that is, contains or lies inside a file or folder the
  command reads is refused (``ingest s --out s --overwrite`` would otherwise replace the recording
  it reads). Derived outputs that the dataset layout places inside a dataset (``labels/``,
  ``detections/``, ``reports/``, ``maps/``) pass ``inside_ok`` for that dataset.
* **``--overwrite`` replaces only what lookaround wrote.** An existing, non-empty output is
  replaced only when its own metadata says which lookaround command wrote it (``dataset.json`` of
  a dataset, ``scene.json`` of a scene, ``config.json`` of a training run, ...) and that kind is
  one the command may replace; anything else is refused with a message naming the folder.

Nothing here deletes anything: the writers swap the finished output into place themselves.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from lookaround_cli.errors import InputError, OutputExistsError


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _format_is(name: str, value: str) -> Callable[[Path], bool]:
    def check(folder: Path) -> bool:
        doc = _json(folder / name)
        return isinstance(doc, dict) and doc.get("format") == value
    return check


def _is_sim_log(folder: Path) -> bool:
    if not (folder / "metadata.yaml").is_file():
        return False
    doc = _json(folder / "ground_truth.json")
    info = doc.get("info") if isinstance(doc, dict) else None
    return isinstance(info, dict) and str(info.get("created_by", "")).startswith("lookaround")


def _is_finetune_run(folder: Path) -> bool:
    doc = _json(folder / "config.json")
    return isinstance(doc, dict) and "train" in doc and "model_config" in doc


def _is_eval_report(folder: Path) -> bool:
    doc = _json(folder / "metrics.json")
    return isinstance(doc, dict) and {"inputs", "boxes", "labels"} <= set(doc) and (folder / "report.md").is_file()


def _is_explore_eval(folder: Path) -> bool:
    doc = _json(folder / "evaluation.json")
    return isinstance(doc, dict) and {"meta", "summary", "episodes"} <= set(doc)


def _is_replay(folder: Path) -> bool:
    return (folder / "goals.json").is_file() and (folder / "trace.csv").is_file() and (folder / "summary.json").is_file()


#: Output kinds, each recognised by the metadata its command writes.
KINDS: dict[str, tuple[str, Callable[[Path], bool]]] = {
    "dataset": ("a lookaround dataset (dataset.json)", _format_is("dataset.json", "lookaround-dataset")),
    "sim-log": ("a simulator log (metadata.yaml + ground_truth.json)", _is_sim_log),
    "scene": ("a simulator scene (scene.json)", _format_is("scene.json", "lookaround-scene")),
    "finetune": ("a finetune run (config.json)", _is_finetune_run),
    "explore-train": ("a goal-policy training run (config.json)", _format_is("config.json", "lookaround-explore-train")),
    "eval": ("an eval report (metrics.json + report.md)", _is_eval_report),
    "explore-eval": ("an explore eval report (evaluation.json)", _is_explore_eval),
    "replay": ("an explore replay (goals.json, trace.csv, summary.json)", _is_replay),
    "table1": ("a bench table1 run (config.json)", _format_is("config.json", "lookaround-table1")),
    "export": ("a label export (lookaround_export.json)", _format_is("lookaround_export.json", "lookaround-export")),
}


def output_kind(path: Path | str) -> str | None:
    """Which lookaround command wrote the folder ``path``, from its own metadata.

    Returns:
        A key of :data:`KINDS`, or None for a folder that no lookaround command wrote (or that
        is not a folder).
    """
    p = Path(path)
    if not p.is_dir():
        return None
    for kind, (_, recognise) in KINDS.items():
        if recognise(p):
            return kind
    return None


def _visible_entries(folder: Path) -> list[Path]:
    # Hidden ".NAME.partial-PID" folders of interrupted writers do not make a folder "used".
    return [p for p in folder.iterdir() if not p.name.startswith(".")]


def _inside(a: Path, b: Path) -> bool:
    return a == b or b in a.parents


def check_not_input(out: Path | str, inputs: Iterable[Path | str | None], what: str = "`out`",
                    inside_ok: Iterable[Path | str | None] = ()) -> Path:
    """Refuse an output that is, contains or lies inside one of the inputs.

    Args:
        out: the output file or folder (relative to the working directory).
        inputs: the files and folders the command reads (None entries and paths that do not exist
            are skipped).
        what: how the output is named in the message (an argument such as ``` `out` ```, which
            the CLI shows as its flag, or a flag such as ``--artefacts``).
        inside_ok: inputs (datasets) whose layout has places for this output inside them.

    Returns:
        ``out`` resolved to an absolute path.

    Raises:
        InputError: naming the output and the input it collides with.
    """
    o = Path(out).expanduser().resolve()
    allowed = {Path(p).expanduser().resolve() for p in inside_ok if p is not None}
    for src in inputs:
        if src is None or not Path(src).expanduser().exists():  # what is not there cannot be overwritten
            continue
        s = Path(src).expanduser().resolve()
        if o == s:
            raise InputError(f"{what} {out} is the input {src}; writing there would destroy it: choose another {what}")
        if _inside(s, o):
            raise InputError(f"{what} {out} contains the input {src}; writing there would destroy it: choose another {what}")
        if _inside(o, s) and s not in allowed:
            raise InputError(f"{what} {out} lies inside the input {src}; choose an {what} outside it")
    return o


def prepare_output_dir(out: Path | str, overwrite: bool, kinds: Sequence[str], what: str = "`out`",
                       inputs: Iterable[Path | str | None] = (), inside_ok: Iterable[Path | str | None] = (),
                       replace_own: bool = False) -> Path:
    """Check that the output folder ``out`` may be written (or replaced), before any work.

    Args:
        out: the output folder.
        overwrite: the user passed ``--overwrite``.
        kinds: keys of :data:`KINDS` this command may replace (its own outputs).
        what: how the output is named in messages.
        inputs: files and folders the command reads (see :func:`check_not_input`).
        inside_ok: inputs the output may lie inside (see :func:`check_not_input`).
        replace_own: replace an output of one of ``kinds`` even without ``overwrite`` (reports
            that a rerun regenerates).

    Returns:
        ``out`` as given (a :class:`Path`), once checked.

    Raises:
        InputError: ``out`` collides with an input, or is a file.
        OutputExistsError: ``out`` exists and is not empty, and either ``overwrite`` is false or
            it is not a lookaround output of one of ``kinds``.
    """
    check_not_input(out, inputs, what, inside_ok)
    p = Path(out)
    if not p.exists():
        return p
    if not p.is_dir():
        raise OutputExistsError(f"{what} {p}: is a file, not a folder; choose another {what}")
    if not _visible_entries(p):
        return p
    kind = output_kind(p)
    if kind is not None and kind in kinds:
        if overwrite or replace_own:
            return p
        raise OutputExistsError(f"{p}: output exists ({KINDS[kind][0]}); choose another {what} or pass `overwrite=True` to replace it")
    wanted = " or ".join(KINDS[k][0] for k in kinds)
    found = f"holds {KINDS[kind][0]}, not {wanted}" if kind else f"holds files no lookaround command wrote (not {wanted})"
    raise OutputExistsError(f"{p}: {found}; refusing to {'replace' if overwrite else 'write into'} it: "
                            f"choose another {what} (a new or empty folder)")


def prepare_output_file(out: Path | str, overwrite: bool, what: str = "`out`",
                        inputs: Iterable[Path | str | None] = (), inside_ok: Iterable[Path | str | None] = ()) -> Path:
    """Check that the output file ``out`` may be written: not an input, not a folder, not there unless ``overwrite``.

    Raises:
        InputError: ``out`` collides with an input or is a folder.
        OutputExistsError: ``out`` exists and ``overwrite`` is false.
    """
    check_not_input(out, inputs, what, inside_ok)
    p = Path(out)
    if p.is_dir():
        raise InputError(f"{what} {p}: is a folder; name a file (e.g. {p / 'labels.json'})")
    if p.exists() and not overwrite:
        raise OutputExistsError(f"{p}: output exists; choose another {what} or pass `overwrite=True`")
    return p
