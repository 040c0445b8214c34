"""Issue 25, data loss: an output never is, holds or lies inside an input, and ``--overwrite`` replaces
only what a lookaround command wrote (``lookaround_cli/io/output_dir.py`` and every command using it)."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from lookaround_cli.cli.app import main
from lookaround_cli.errors import InputError, OutputExistsError
from lookaround_cli.io.output_dir import check_not_input, output_kind, prepare_output_dir

INTR = ["--fx", "518", "--fy", "519", "--cx", "325.5", "--cy", "253.5"]


def run(capsys, *args) -> tuple[int, str]:
    rc = main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out + cap.err


def tree_digest(root: Path) -> dict[str, str]:
    """Relative path -> sha256 of every file under ``root``."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def recording(tmp_path, shared_data) -> Path:
    """A copy of a real posed RGB-D folder (slambook2: colour/, depth/, pose.txt, LICENSE)."""
    src = tmp_path / "s"
    shutil.copytree(shared_data / "slambook2_rgbd", src)
    return src


def test_ingest_never_writes_over_its_source(recording, capsys, monkeypatch):
    before = tree_digest(recording)
    monkeypatch.chdir(recording.parent)
    cases = [("s", "is the input"), ("s/sub", "lies inside the input"), (".", "contains the input"),
             (str(recording), "is the input")]
    for out, text in cases:
        rc, msg = run(capsys, "ingest", "s", "--out", out, "--overwrite", *INTR)
        assert rc == 2 and text in msg and "\n" not in msg.strip(), msg
    assert tree_digest(recording) == before  # colour/, depth/, pose.txt, LICENSE all there, byte for byte
    assert not list(recording.parent.glob(".*partial*"))


def test_overwrite_replaces_only_a_lookaround_dataset(recording, tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("my notes")
    rc, msg = run(capsys, "ingest", recording, "--out", mine, "--overwrite", *INTR)
    assert rc == 2 and str(mine) in msg and "no lookaround command wrote" in msg
    assert (mine / "notes.txt").read_text() == "my notes"
    ds = tmp_path / "ds"
    assert run(capsys, "ingest", recording, "--out", ds, *INTR)[0] == 0
    rc, msg = run(capsys, "ingest", recording, "--out", ds, *INTR)
    assert rc == 2 and "--overwrite" in msg
    assert run(capsys, "ingest", recording, "--out", ds, "--overwrite", "--stride", "2", *INTR)[0] == 0
    assert json.loads((ds / "dataset.json").read_text())["frame_count"] == 3
    # a scene is a lookaround output too, but not a dataset: ingest does not replace it
    (tmp_path / "scene").mkdir()
    (tmp_path / "scene" / "scene.json").write_text(json.dumps({"format": "lookaround-scene"}))
    rc, msg = run(capsys, "ingest", recording, "--out", tmp_path / "scene", "--overwrite", *INTR)
    assert rc == 2 and "holds a simulator scene" in msg and (tmp_path / "scene" / "scene.json").is_file()


def test_label_and_eval_outputs_never_replace_inputs(tmp_path, capsys):
    from lookaround_cli.detection.synthetic import make_synthetic_dataset

    ds = make_synthetic_dataset(tmp_path / "ds", frames=3)
    gt = ds / "annotations" / "ground_truth.json"
    before = gt.read_bytes()
    rc, msg = run(capsys, "label", ds, "-d", "gt", "--out", gt, "--overwrite", "--no-artefacts")
    assert rc == 2 and "lies inside the input" in msg and gt.read_bytes() == before
    rc, msg = run(capsys, "label", ds, "-d", "gt", "--out", tmp_path / "l.json", "--artefacts", ds, "--no-artefacts")
    assert rc == 2 and "is the input" in msg
    # eval: a report folder that holds someone else's files is refused, a report of eval is replaced
    (tmp_path / "rep").mkdir()
    (tmp_path / "rep" / "mine.txt").write_text("x")
    pred = ds / "labels" / "synthetic.json"
    rc, msg = run(capsys, "eval", "--gt", gt, "--pred", pred, "--out", tmp_path / "rep")
    assert rc == 2 and "no lookaround command wrote" in msg
    rc, msg = run(capsys, "eval", "--gt", gt, "--pred", pred, "--out", ds / "annotations")
    assert rc == 2 and "contains the input" in msg
    for _ in range(2):
        assert run(capsys, "eval", "--gt", gt, "--pred", pred, "--out", tmp_path / "rep2")[0] == 0
    assert output_kind(tmp_path / "rep2") == "eval"


def test_sim_outputs(tmp_path, capsys):
    from lookaround_cli.detection.synthetic import make_synthetic_dataset

    ds = make_synthetic_dataset(tmp_path / "ds", frames=2)
    before = tree_digest(ds)
    rc, msg = run(capsys, "sim", "scene", "--seed", "1", "--out", ds, "--overwrite")
    assert rc == 2 and "holds a lookaround dataset" in msg and tree_digest(ds) == before
    scene = tmp_path / "scene"
    assert run(capsys, "sim", "scene", "--seed", "1", "--out", scene)[0] == 0
    rc, msg = run(capsys, "sim", "record", scene, "--out", scene, "--steps", "1", "--overwrite")
    assert rc == 2 and "is the input" in msg and output_kind(scene) == "scene"
    assert run(capsys, "sim", "scene", "--seed", "2", "--out", scene, "--overwrite")[0] == 0


def test_detections_name_and_foreign_cache_folder(tmp_path):
    from lookaround_cli.detection.cache import cache_dir, run_detection
    from lookaround_cli.detection.synthetic import make_synthetic_dataset
    from lookaround_cli.io.dataset import Dataset

    ds = Dataset(make_synthetic_dataset(tmp_path / "ds", frames=2, pseudo_labels=False))
    with pytest.raises(InputError, match="plain folder name"):
        cache_dir(ds, "../rgb")
    foreign = ds.root / "detections" / "mine"
    foreign.mkdir(parents=True)
    (foreign / "x.txt").write_text("keep")

    from types import SimpleNamespace

    # never run: the refusal comes before any inference
    det = SimpleNamespace(info=SimpleNamespace(to_dict=lambda: {}), bf16=False,
                          config=SimpleNamespace(result_settings=lambda: {}, chunk_size=32))
    with pytest.raises(OutputExistsError, match="not lookaround detections"):
        run_detection(ds, "mine", det, overwrite=True)
    assert (foreign / "x.txt").read_text() == "keep"


def test_rule_itself(tmp_path):
    a = tmp_path / "a"
    (a / "b").mkdir(parents=True)
    f = a / "b" / "f.txt"
    f.write_text("x")
    with pytest.raises(InputError, match="is the input"):
        check_not_input(a, [a])
    with pytest.raises(InputError, match="contains the input"):
        check_not_input(tmp_path, [f])
    with pytest.raises(InputError, match="lies inside the input"):
        check_not_input(a / "b" / "c", [a])
    assert check_not_input(a / "b" / "c", [a], inside_ok=[a]) == (a / "b" / "c").resolve()
    assert check_not_input(tmp_path / "new", [a, tmp_path / "missing"]) == (tmp_path / "new").resolve()
    # a symlink to an input is the input
    (tmp_path / "link").symlink_to(a)
    with pytest.raises(InputError, match="is the input"):
        check_not_input(tmp_path / "link", [a])
    # kinds
    with pytest.raises(OutputExistsError, match="no lookaround command wrote"):
        prepare_output_dir(a, True, ("dataset",))
    with pytest.raises(OutputExistsError, match="is a file"):
        prepare_output_dir(f, True, ("dataset",))
    (tmp_path / "empty").mkdir()
    assert prepare_output_dir(tmp_path / "empty", False, ("dataset",)) == tmp_path / "empty"
    (tmp_path / "hidden").mkdir()
    (tmp_path / "hidden" / ".x.partial-1").mkdir()  # a killed writer's leftovers do not make it used
    assert prepare_output_dir(tmp_path / "hidden", False, ("dataset",)) == tmp_path / "hidden"
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.json").write_text(json.dumps({"train": {}, "model_config": {}}))
    assert output_kind(run_dir) == "finetune"
    with pytest.raises(OutputExistsError, match="pass `overwrite=True`"):
        prepare_output_dir(run_dir, False, ("finetune",))
    assert prepare_output_dir(run_dir, True, ("finetune",)) == run_dir


def test_table1_overwrite_needs_a_table1_run(tmp_path):
    """`bench table1 --overwrite` deleted any folder with a config.json: now only a table1 run."""
    from lookaround_cli.bench.config import QUICK
    from lookaround_cli.bench.table1 import Table1Run

    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text(json.dumps({"train": {}, "model_config": {}}))  # a finetune run
    (out / "model.pt").write_bytes(b"weights")
    with pytest.raises(InputError, match="not a table1 output folder"):
        Table1Run(QUICK, out, log=lambda m: None).prepare(overwrite=True)
    assert (out / "model.pt").read_bytes() == b"weights"
