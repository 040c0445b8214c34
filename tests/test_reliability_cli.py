"""Issue 25: exit codes, usage errors, Ctrl-C, messages and output a person reads, through the real CLI."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lookaround_cli.cli.app import main

REPO = Path(__file__).resolve().parents[1]
BUNDLED_LOG = REPO / "data_samples" / "logs" / "source-seed1-frontier"


def run(capsys, *args) -> tuple[int, str]:
    rc = main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out + cap.err


def cli(*args, cwd: Path | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """The console script in a fresh process (stdout/stderr are pipes: no terminal)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("COLUMNS", None)
    return subprocess.run([sys.executable, "-m", "lookaround_cli", *map(str, args)], cwd=cwd or REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("args, message", [
    (["ingest", "somewhere"], "Missing option '--out'"),
    (["ingest", "somewhere", "--out", "x", "--bogus"], "No such option: --bogus"),
    (["ingest", "somewhere", "--out", "x", "--stride", "abc"], "Invalid value for '--stride'"),
    (["nosuch"], "No such command 'nosuch'"),
])
def test_usage_errors_exit_2_with_the_usage_message(capsys, args, message):
    rc, out = run(capsys, *args)
    assert rc == 2
    assert "Usage: lookaround" in out and message in out
    assert "internal error" not in out


def test_bare_command_prints_help_and_exits_2(capsys):
    rc, out = run(capsys)
    assert rc == 2 and "Commands" in out and "internal error" not in out


def test_flags_show_no_value_type_in_help(capsys):
    rc, out = run(capsys, "ingest", "--help")
    assert rc == 0
    assert "--overwrite" in out and "<bool>" not in out
    assert "<path>" in out  # options that take a value still show it


def test_ctrl_c_during_ingest_exits_130_and_says_what_was_kept(tmp_path):
    """SIGINT while ingest works: exit 130, a message, and nothing half-written left behind."""
    out = tmp_path / "ds"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "lookaround_cli", "--debug", "ingest", str(BUNDLED_LOG), "--out", str(out),
                             "--workers", "1", "--rgb-format", "png", "--depth-png-level", "9"],
                            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    # The writer's hidden temporary folder appears when the work starts.
    while not list(tmp_path.glob(".ds.partial-*")) and proc.poll() is None and time.time() - t0 < 60:
        time.sleep(0.01)
    assert proc.poll() is None, "ingest ended before it could be interrupted"
    time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    # 130, or death by SIGINT (-2 here), which a shell reports as 130 too: CPython re-raises the signal at
    # exit when a KeyboardInterrupt passed through one of its internal code runners on the way.
    assert proc.returncode in (130, -signal.SIGINT), stderr
    assert "interrupted" in stderr and "nothing was written" in stderr and "rerun" in stderr
    assert "Traceback" not in stderr
    assert not out.exists() and not list(tmp_path.glob(".ds.*"))


def test_eval_refuses_predictions_on_other_images(tmp_path, capsys):
    gt = {"images": [{"id": 1, "file_name": "rgb/000000.png", "width": 10, "height": 10}],
          "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [1, 1, 4, 4], "area": 16, "iscrowd": 0}],
          "categories": [{"id": 1, "name": "tv"}]}
    pred = [{"image_id": 7, "category_id": 1, "bbox": [1, 1, 4, 4], "score": 0.9}]
    (tmp_path / "gt.json").write_text(json.dumps(gt))
    (tmp_path / "pred.json").write_text(json.dumps(pred))
    rc, out = run(capsys, "eval", "--gt", tmp_path / "gt.json", "--pred", tmp_path / "pred.json")
    assert rc == 2
    line = out.strip()
    assert "\n" not in line and "gt.json" in line and "pred.json" in line
    assert "id 7" in line and "id 1 (rgb/000000.png)" in line
    assert not (tmp_path / "eval-pred").exists()
    # one prediction on a ground-truth image: evaluated as before
    pred.append({"image_id": 1, "category_id": 1, "bbox": [1, 1, 4, 4], "score": 0.8})
    (tmp_path / "pred.json").write_text(json.dumps(pred))
    rc, out = run(capsys, "eval", "--gt", tmp_path / "gt.json", "--pred", tmp_path / "pred.json")
    assert rc == 0 and json.loads((tmp_path / "eval-pred" / "metrics.json").read_text())["boxes"]["map50"] == pytest.approx(1.0)


def test_checkpoint_errors_say_what_the_file_is(tmp_path, capsys):
    import torch

    from lookaround_cli.detection.checkpoint import read_checkpoint
    from lookaround_cli.errors import InputError

    rnd = tmp_path / "random.pt"
    rnd.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    trunc = tmp_path / "trunc.pt"
    torch.save({"w": torch.zeros(1000)}, tmp_path / "full.pt")
    trunc.write_bytes((tmp_path / "full.pt").read_bytes()[:300])
    unsafe = tmp_path / "unsafe.pt"
    import datetime

    torch.save({"when": datetime.date(2020, 1, 1)}, unsafe)
    cases = {rnd: "not a torch checkpoint", empty: "file is empty", trunc: "damaged or truncated",
             unsafe: "Python objects beyond tensors (datetime.date)"}
    for path, text in cases.items():
        with pytest.raises(InputError) as e:
            read_checkpoint(path)
        msg = str(e.value)
        assert text in msg and str(path) in msg and "\n" not in msg
        assert "weights_only=False" not in msg and "weights_only" not in msg
    # random bytes never get the advice to re-save a state_dict
    with pytest.raises(InputError) as e:
        read_checkpoint(rnd)
    assert "state_dict" not in str(e.value)
    rc, out = run(capsys, "eval", "--weights", rnd, "--dataset", tmp_path)
    assert rc == 2


def test_empty_bag_says_file_is_empty(tmp_path, capsys):
    for name in ("empty.bag", "empty.mcap", "empty.db3"):
        (tmp_path / name).write_bytes(b"")
        for cmd in (["info", tmp_path / name], ["ingest", tmp_path / name, "--out", tmp_path / "o"]):
            rc, out = run(capsys, *cmd)
            assert rc == 2 and "file is empty" in out and "bad header" not in out


def test_tables_are_not_cut_without_a_terminal():
    """`info` into a pipe (a log, CI): every topic name whole, not `/camer...`."""
    p = cli("info", BUNDLED_LOG)
    assert p.returncode == 0, p.stderr
    text = p.stdout + p.stderr
    for topic in ("/camera/aligned_depth_to_color/image_raw/compressedDepth", "/camera/color/image_raw/compressed",
                  "/camera/color/camera_info"):
        assert topic in text
    assert "…" not in text and "..." not in text.split("ingest would use")[0]


def test_summaries_do_not_repeat_words(tmp_path, capsys, shared_data):
    src = shared_data / "slambook2_rgbd"
    rc, out = run(capsys, "ingest", src, "--out", tmp_path / "ds", "--fx", 518, "--fy", 519, "--cx", 325.5, "--cy", 253.5)
    assert rc == 0, out
    assert "folder folder" not in out and "posed RGB-D folder" in out
    rc, out = run(capsys, "info", tmp_path / "ds")
    assert rc == 0 and "camera camera" not in out and "640x480  fx=518.0" in out


def test_ingest_warns_about_depth_scale_at_the_end(tmp_path, capsys, shared_data):
    """The warnings `info` gives a dataset, said by ingest itself (depth read at the wrong scale)."""
    src = shared_data / "slambook2_rgbd"
    args = ["ingest", src, "--fx", 518, "--fy", 519, "--cx", 325.5, "--cy", 253.5]
    rc, out = run(capsys, *args, "--out", tmp_path / "wrong", "--depth-scale", 100)
    assert rc == 0
    assert "warning:" in out and "maybe wrong depth scale" in out
    rc, info_out = run(capsys, "info", tmp_path / "wrong")
    assert "maybe wrong depth scale" in info_out  # the same check
    rc, out = run(capsys, *args, "--out", tmp_path / "right")
    assert rc == 0 and "depth scale" not in out


def test_explore_train_ctrl_c_exits_130(tmp_path, capsys, monkeypatch):
    """Training catches Ctrl-C to write a checkpoint; the command then exits 130 (it exited 0)."""
    import lookaround_cli.policy.training as training

    def stopped(refs, out, cfg, **kw):
        return training.TrainResult(Path(out), Path(out) / "policy.pt", 10, 1, 1.0, stopped_early=True)

    monkeypatch.setattr(training, "train", stopped)
    rc, out = run(capsys, "explore", "train", "--scenes", "source:1", "--steps", "10", "--out", tmp_path / "run")
    assert rc == 130 and "rerun with --resume" in out and str(tmp_path / "run" / "checkpoints") in out
