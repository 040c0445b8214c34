"""A damaged dataset.json, scene.json or label file is a one-line error naming the file (io.coco.read_json)."""

from __future__ import annotations

from pathlib import Path

import pytest

from lookaround_cli.detection.train_data import LabelledFrames, LabelSource
from lookaround_cli.errors import InputError
from lookaround_cli.io.dataset import Dataset
from lookaround_cli.labeling.synthetic import write_box_dataset
from lookaround_cli.sim.scene import Scene


def test_damaged_json_inputs_name_the_file(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    write_box_dataset(root, episodes=1, frames=2, width=32, height=24, seed=0)
    labels = root / "labels" / "bad.json"
    labels.parent.mkdir(parents=True, exist_ok=True)
    labels.write_text("{")
    with pytest.raises(InputError, match=r"bad\.json: labels file is invalid JSON \("):
        LabelledFrames([LabelSource(root, labels)], ("tv",))
    (root / "dataset.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match=r"dataset\.json: dataset file is not a JSON text file$"):
        Dataset(root)
    scene = tmp_path / "scene"
    scene.mkdir()
    (scene / "scene.json").write_text("[1,")
    with pytest.raises(InputError, match=r"scene\.json: scene file is invalid JSON \("):
        Scene.load(scene)
