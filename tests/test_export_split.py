"""labeling.export_split: what the YOLO and COCO exports share (frames per split, the staged folder)."""

from __future__ import annotations

from pathlib import Path

import pytest

from lookaround_cli.labeling.export_split import EXPORT_MARKER, split_frames, staged_export


def _labels() -> dict:
    images = [{"id": i, "file_name": f"{ep}/rgb/{i % 3:06d}.jpg", "episode": ep, "frame_index": i % 3}
              for i, ep in zip(range(1, 7), ["a", "a", "a", "b", "b", "b"])]
    anns = [{"id": 10, "image_id": 3}, {"id": 11, "image_id": 3}, {"id": 12, "image_id": 5}]
    return {"images": images, "annotations": anns, "categories": [{"id": 1, "name": "tv"}]}


def test_split_frames_names_and_annotations() -> None:
    frames = split_frames(_labels(), val_fraction=0.34)
    # the last frame of each episode goes to val (frame_index order), the rest to train
    assert [f.image["id"] for f in frames["train"]] == [3, 1, 6, 4]
    assert [f.image["id"] for f in frames["val"]] == [2, 5]
    # file names clash across episodes, so the folders are joined into the name
    assert frames["val"][0].name == "a_rgb_000002.jpg"
    assert [a["id"] for a in frames["train"][0].annotations] == [10, 11]
    assert [a["id"] for a in frames["val"][1].annotations] == [12]
    assert frames["train"][1].annotations == []


def test_staged_export_commits_or_leaves_nothing(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    root.mkdir()
    out = tmp_path / "export"
    with pytest.raises(RuntimeError):
        with staged_export(out, False, root, "yolo") as tmp:
            (tmp / "half.txt").write_text("x")
            raise RuntimeError("interrupted")
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["ds"]
    with staged_export(out, False, root, "coco") as tmp:
        (tmp / "done.txt").write_text("y")
        assert not out.exists()  # in place only once the block ends
    assert (out / "done.txt").read_text() == "y" and (out / EXPORT_MARKER).is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "export"]
