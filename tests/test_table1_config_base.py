"""Table I configs as a base plus overrides (``base:``, ``unset:``), and every committed result's
recorded config still read, from its override file, as the same run."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest

from lookaround_cli.bench.config import Table1Config, config_to_dict, load_table1_config, read_table1_file
from lookaround_cli.bench.table1 import Table1Run, same_run
from lookaround_cli.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_override_merges_tables_and_replaces_lists(tmp_path: Path) -> None:
    _write(tmp_path / "base.yaml", "seeds: [0, 1, 2]\ntest_views: 30\nfinetune: {lr: 0.001, epochs: 3}\n"
           "label: {min_view_support: 0.2, map: {voxel_size: 0.1, min_instance_voxels: 4}}\n")
    (tmp_path / "sub").mkdir()
    _write(tmp_path / "sub" / "v.yaml", "base: ../base.yaml\nseeds: [5]\nfinetune: {epochs: 1}\nlabel: {map: {voxel_size: 0.05}}\n")
    values = read_table1_file(tmp_path / "sub" / "v.yaml")
    assert values == {"seeds": [5], "test_views": 30, "finetune": {"lr": 0.001, "epochs": 1},
                      "label": {"min_view_support": 0.2, "map": {"voxel_size": 0.05, "min_instance_voxels": 4}}}
    cfg = load_table1_config(tmp_path / "sub" / "v.yaml")
    assert cfg.seeds == (5,) and cfg.test_views == 30
    assert cfg.finetune["epochs"] == 1 and cfg.finetune["lr"] == 0.001
    # the finetune keys the files do not name keep the defaults
    assert cfg.finetune["batch_size"] == Table1Config().finetune["batch_size"]
    # the same values written out in full resolve to the same config
    full = _write(tmp_path / "full.yaml", json.dumps(values))
    assert config_to_dict(load_table1_config(full)) == config_to_dict(cfg)


def test_chain_and_unset(tmp_path: Path) -> None:
    _write(tmp_path / "a.yaml", "label: {merge_codetected: true, min_view_support: 0.2}\nfinetune: {lr: 0.001}\n")
    _write(tmp_path / "b.yaml", "base: a.yaml\nfinetune: {epochs: 2}\n")
    _write(tmp_path / "c.yaml", "base: b.yaml\nunset: [label.merge_codetected, finetune.lr]\n")
    assert read_table1_file(tmp_path / "c.yaml") == {"label": {"min_view_support": 0.2}, "finetune": {"epochs": 2}}
    cfg = load_table1_config(tmp_path / "c.yaml")
    assert cfg.label == {"min_view_support": 0.2}
    assert cfg.finetune["lr"] == Table1Config().finetune["lr"]


@pytest.mark.parametrize("files, message", [
    ({"a.yaml": "base: b.yaml\n", "b.yaml": "base: a.yaml\n"}, "cycle"),
    ({"a.yaml": "base: a.yaml\n"}, "cycle"),
    ({"a.yaml": "base: missing.yaml\n"}, "does not exist"),
    ({"a.yaml": "base: [x]\n"}, "must be a file name"),
    ({"a.yaml": "unset: [label.nothing]\n"}, "is not set"),
    ({"a.yaml": "unset: label.x\n"}, "list of dotted keys"),
])
def test_bad_bases_are_one_line_errors(tmp_path: Path, files: dict[str, str], message: str) -> None:
    for name, text in files.items():
        _write(tmp_path / name, text)
    with pytest.raises(InputError, match=message) as e:
        load_table1_config(tmp_path / "a.yaml")
    assert "a.yaml" in str(e.value) and "\n" not in str(e.value)


def _configs() -> list[Path]:
    return sorted(BENCH.glob("table1*.yaml"))


def test_every_committed_run_is_read_as_the_same_run() -> None:
    """Each result folder's ``config.json`` and its config file (written as overrides) describe the
    same run, so ``bench table1 --config`` resumes it instead of refusing or starting again."""
    checked = 0
    for path in _configs():
        out = BENCH / "results" / path.stem
        recorded = out / "config.json"
        if not recorded.is_file():
            continue
        doc = Table1Run(load_table1_config(path), out).config_doc()
        assert same_run(json.loads(recorded.read_text()), doc), f"{path.name} no longer resumes {out}"
        checked += 1
    assert checked >= 15, "the committed Table I results are missing"


def test_variants_are_small_overrides_not_copies() -> None:
    """Every Table I variant names a base, and no two config files of benchmarks/ share more than a
    few setting lines."""
    lines = {}
    for path in _configs():
        if path.name != "table1.yaml":
            assert "\nbase: " in "\n" + path.read_text(), f"{path.name}: no base"
    for path in sorted(BENCH.glob("*.yaml")):
        read_table1_file(path)  # every config reads, its bases included
        lines[path.name] = {ln.split("#")[0].strip() for ln in path.read_text().splitlines()} - {""}
    for (a, la), (b, lb) in itertools.combinations(lines.items(), 2):
        shared = la & lb
        assert len(shared) <= 5, f"{a} and {b} repeat {len(shared)} lines: {sorted(shared)}"
