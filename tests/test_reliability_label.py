"""Issue 25: label with relative paths from another directory, on a y-up folder dataset, and sample
pictures that show labels."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from lookaround_cli.cli.app import main
from lookaround_cli.errors import InputError
from lookaround_cli.geometry.up_axis import estimate_up_axis, world_is_z_up

REPO = Path(__file__).resolve().parents[1]
BUNDLED_LOG = REPO / "data_samples" / "logs" / "source-seed1-frontier"


def run(capsys, *args) -> tuple[int, str]:
    rc = main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out + cap.err


@pytest.fixture(scope="module")
def sim_ds(tmp_path_factory) -> Path:
    """20 frames of the bundled simulator log (z-up world, ground truth attached)."""
    root = tmp_path_factory.mktemp("lab")
    assert main(["ingest", str(BUNDLED_LOG), "--out", str(root / "ds"), "--stride", "3", "--max-frames", "20"]) == 0
    return root / "ds"


def _boxes(path: Path) -> list:
    coco = json.loads(path.read_text())
    return sorted((a["image_id"], a["category_id"], tuple(np.round(a["bbox"], 1))) for a in coco["annotations"]
                  if not a.get("iscrowd"))


def test_relative_dataset_path_from_another_directory(sim_ds, tmp_path, capsys, monkeypatch):
    """`label ds_demo ...` writes ds_demo/labels/METHOD.json (not ds_demo/ds_demo/...) and finetune finds it."""
    work = tmp_path / "work"
    shutil.copytree(sim_ds, work / "ds_demo")
    monkeypatch.chdir(work)
    rc, out = run(capsys, "label", "ds_demo", "-d", "gt", "--method", "seal", "--no-artefacts")
    assert rc == 0, out
    assert (work / "ds_demo" / "labels" / "seal.json").is_file()
    assert not (work / "ds_demo" / "ds_demo").exists()
    from lookaround_cli.detection.train_data import LabelSource

    src = LabelSource.parse("ds_demo:labels/seal.json")
    assert src.labels_path().resolve() == (work / "ds_demo" / "labels" / "seal.json")
    # from a sub-directory, with ../ paths
    (work / "sub").mkdir()
    monkeypatch.chdir(work / "sub")
    rc, out = run(capsys, "label", "../ds_demo", "-d", "gt", "--method", "self-training", "--no-artefacts")
    assert rc == 0 and (work / "ds_demo" / "labels" / "self-training.json").is_file()
    rc, out = run(capsys, "eval", "--gt", "../ds_demo/annotations/ground_truth.json", "--pred", "../ds_demo/labels/seal.json")
    assert rc == 0 and (work / "ds_demo" / "labels" / "eval-seal" / "metrics.json").is_file()


def _as_y_up(src: Path, dst: Path) -> np.ndarray:
    """Copy a z-up dataset into a y-up world (new y = old z), marked as a folder dataset's "as given" world."""
    shutil.copytree(src, dst)
    A = np.eye(4)
    A[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
    lines = [json.loads(s) for s in (dst / "frames.jsonl").read_text().splitlines()]
    for d in lines:
        d["T_world_cam"] = (A @ np.asarray(d["T_world_cam"]).reshape(4, 4)).reshape(-1).tolist()
    (dst / "frames.jsonl").write_text("".join(json.dumps(d) + "\n" for d in lines))
    meta = json.loads((dst / "dataset.json").read_text())
    meta["source"]["inputs"] = [{"type": "folder", "world_up": "as given (not z-up)"}]
    (dst / "dataset.json").write_text(json.dumps(meta))
    shutil.rmtree(dst / "labels", ignore_errors=True)
    return A


def test_label_on_a_y_up_dataset_matches_the_z_up_one(sim_ds, tmp_path, capsys):
    """The same frames in a y-up world give the same labels (the floor is found along world y)."""
    _as_y_up(sim_ds, tmp_path / "yup")
    rc, out = run(capsys, "label", sim_ds, "-d", "gt", "--no-artefacts", "--out", tmp_path / "z.json")
    assert rc == 0
    rc, out = run(capsys, "label", tmp_path / "yup", "-d", "gt", "--no-artefacts", "--out", tmp_path / "y.json")
    assert rc == 0 and "up is world +y" in out
    z, y = _boxes(tmp_path / "z.json"), _boxes(tmp_path / "y.json")
    assert len(z) > 5 and y == z


def test_up_axis_of_real_folders_and_refusal(shared_data):
    from lookaround_cli.io.folder import FolderOptions, scan_folder

    # slambook2's poses are in its first camera's frame (y down): up is -y
    scan = scan_folder(shared_data / "slambook2_rgbd", FolderOptions(fx=518, fy=519, cx=325.5, cy=253.5))
    up = estimate_up_axis(np.stack([f.T_world_cam for f in scan.frames if f.T_world_cam is not None]))
    assert up.name == "-y" and up.agreement > 0.95
    np.testing.assert_allclose(up.R_zup_world @ up.up, [0, 0, 1], atol=1e-12)
    # cameras rolled every way: no down direction, a clear refusal
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation

    T = np.tile(np.eye(4), (50, 1, 1))
    T[:, :3, :3] = Rotation.random(50, random_state=rng).as_matrix()
    with pytest.raises(InputError, match="do not agree on a down direction"):
        estimate_up_axis(T, "ds")
    # an oblique up is kept (not snapped) and rotated exactly onto +z
    R = Rotation.from_euler("x", 50, degrees=True).as_matrix()
    T2 = np.tile(np.eye(4), (4, 1, 1))
    for i, yaw in enumerate(np.radians([0, 90, 180, 270])):
        fwd, down = np.array([np.cos(yaw), np.sin(yaw), 0.0]), np.array([0.0, 0.0, -1.0])
        T2[i, :3, :3] = R @ np.stack([np.cross(down, fwd), down, fwd], axis=1)  # level cameras, tilted world
    up = estimate_up_axis(T2)
    assert up.name == "estimated" and up.agreement == pytest.approx(1.0)
    np.testing.assert_allclose(up.up, R @ [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(up.R_zup_world @ up.up, [0, 0, 1], atol=1e-9)
    assert world_is_z_up({"source": {"format": "rosbag2"}})
    assert not world_is_z_up({"source": {"inputs": [{"world_up": "as given (not z-up)"}]}})


def test_sample_pictures_show_labelled_frames(sim_ds, tmp_path, capsys):
    ds = tmp_path / "ds"
    shutil.copytree(sim_ds, ds)
    rc, out = run(capsys, "label", ds, "-d", "gt", "--method", "seal")
    assert rc == 0
    coco = json.loads((ds / "labels" / "seal.json").read_text())
    samples = coco["info"]["samples"]
    labelled = {a["image_id"] - 1 for a in coco["annotations"] if not a.get("iscrowd")}
    assert samples and len(labelled) > len(samples) // 2
    for p in samples:
        frame = int(Path(p).stem.split("_")[1])
        assert frame in labelled, f"{p} shows a frame without labels"
        import cv2

        img = cv2.imread(p)
        W = json.loads((ds / "dataset.json").read_text())["cameras"]["cam0"]["width"]
        assert img.shape[1] == 2 * W  # the detector's view beside the labels
