"""Issue 25, fuzz: truncated and bit-flipped copies of every supported log format, fed to `info` and
`ingest`, end in one line of error (exit 2) within a time limit: never a traceback, an internal
error or a hang. A bit flip that lands in pixel data may leave a log that ingests fine (exit 0):
only a truncated file must be refused (or, SQLite losing free pages at its end, still give every frame).

The logs are small ones written with the project's own writers (3 frames of 32x24).
"""

from __future__ import annotations

import shutil
import signal
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from lookaround_cli.cli.app import main
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.geometry.se3 import make_transform, to_quat_trans

S = 1_000_000_000
T0 = 1_700_000_000 * S
W, H = 32, 24
INTR = Intrinsics(30.0, 30.0, 15.5, 11.5, W, H)
N = 3
TIME_LIMIT_S = 30  # per command; a healthy run takes well under a second
TRUNCATE_AT = (0.03, 0.3, 0.6, 0.97)
FLIPS = 5  # bit-flipped copies per format, 24 flipped bits each
FOLDER_INTR = ["--fx", "30", "--fy", "30", "--cx", "15.5", "--cy", "11.5"]


def _colour(i: int) -> np.ndarray:
    return np.random.default_rng(i).integers(0, 256, (H, W, 3), dtype=np.uint8)


def _depth_mm(i: int) -> np.ndarray:
    return np.full((H, W), 1000 + 10 * i, np.uint16)


def _pose(i: int) -> np.ndarray:
    return make_transform(np.eye(3), np.array([0.1 * i, 0.0, 0.0]))


def _ros(path: Path, storage: str) -> None:
    from lookaround_cli.io.rosbag_writer import RosLogWriter

    with RosLogWriter(path, storage=storage) as w:
        for i in range(N):
            st = T0 + i * S // 10
            w.write_tf(st, [("map", "cam", _pose(i))])
            w.write_camera_info("/camera/color/camera_info", st, "cam", INTR)
            w.write_image("/camera/color/image_raw", st, "cam", _colour(i), "rgb8")
            w.write_image("/camera/aligned_depth_to_color/image_raw", st, "cam", _depth_mm(i), "16UC1")


def _foxglove(path: Path) -> None:
    import foxglove_factory as ff

    recs = []
    for i in range(N):
        st = T0 + i * S // 10
        q, t = to_quat_trans(_pose(i))
        recs.append(("/tf", "foxglove.FrameTransform", st, ff.frame_transform(st, "map", "cam", t, q)))
        recs.append(("/camera/calibration", "foxglove.CameraCalibration", st,
                     ff.calibration(st, "cam", W, H, INTR.K.reshape(-1).tolist(), [], "plumb_bob")))
        recs.append(("/camera/color", "foxglove.RawImage", st, ff.raw_image(st, "cam", W, H, "rgb8", W * 3, _colour(i).tobytes())))
        recs.append(("/camera/depth", "foxglove.RawImage", st, ff.raw_image(st, "cam", W, H, "16UC1", W * 2,
                                                                            _depth_mm(i).astype("<u2").tobytes())))
    ff.write_mcap(path, recs, "protobuf")


def _tum(path: Path) -> None:
    (path / "rgb").mkdir(parents=True)
    (path / "depth").mkdir()
    rgb, dep, gt = ["# rgb"], ["# depth"], ["# timestamp tx ty tz qx qy qz qw"]
    for i in range(N):
        t = 1.0 + 0.1 * i
        cv2.imwrite(str(path / "rgb" / f"{t:.6f}.png"), cv2.cvtColor(_colour(i), cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(path / "depth" / f"{t:.6f}.png"), (_depth_mm(i).astype(np.uint32) * 5).astype(np.uint16))
        rgb.append(f"{t:.6f} rgb/{t:.6f}.png")
        dep.append(f"{t:.6f} depth/{t:.6f}.png")
        gt.append(f"{t:.6f} {0.1 * i:.3f} 0 0 0 0 0 1")
    for name, lines in (("rgb.txt", rgb), ("depth.txt", dep), ("groundtruth.txt", gt)):
        (path / name).write_text("\n".join(lines) + "\n")


def _make(kind: str, root: Path) -> tuple[Path, list[Path], list[str]]:
    """Write a valid log of ``kind``; return (input path, files to damage inside it, extra ingest args)."""
    from lookaround_cli.io.rosbag_writer import storage_file

    if kind == "ros1-bag":
        p = root / "log.bag"
        _ros(p, "ros1")
        return p, [p], []
    if kind in ("ros2-sqlite3-dir", "ros2-db3"):
        d = root / "bag"
        _ros(d, "sqlite3")
        f = storage_file(d)
        return (d if kind == "ros2-sqlite3-dir" else f), [f], []
    if kind == "ros2-mcap":
        d = root / "bag"
        _ros(d, "mcap")
        f = storage_file(d)
        return f, [f], []
    if kind == "foxglove-mcap":
        p = root / "log.mcap"
        _foxglove(p)
        return p, [p], []
    if kind == "tum-folder":
        p = root / "tum"
        _tum(p)
        return p, [p / "rgb.txt", p / "groundtruth.txt", sorted((p / "depth").iterdir())[1]], FOLDER_INTR
    raise AssertionError(kind)


class _Hang(BaseException):
    """Raised by the alarm: not an Exception, so the CLI's handler cannot turn it into an exit code."""


def _timed(fn: Callable[[], int]) -> int:
    def on_alarm(signum, frame):
        raise _Hang

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(TIME_LIMIT_S)
    try:
        return fn()
    except _Hang:
        pytest.fail(f"no answer within {TIME_LIMIT_S} s")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _check(capsys, args: list[str], must_fail: bool, what: str, out: Path | None = None) -> None:
    rc = _timed(lambda: main(args))
    cap = capsys.readouterr()
    err = cap.err.strip()
    if must_fail and rc == 0 and out is not None:
        # SQLite can lose free pages at its end and still hold every message: then nothing was lost.
        import json

        assert json.loads((out / "dataset.json").read_text())["frame_count"] == N, f"{what}: frames silently lost"
    else:
        assert rc in ((2,) if must_fail else (0, 2)), f"{what}: exit {rc}: {err[-800:]}"
    assert "Traceback" not in err and "internal error" not in err, f"{what}: {err[-800:]}"
    if rc == 2:
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), f"{what}: {err[-800:]}"


def _mutants(data: bytes, rng: np.random.Generator) -> list[tuple[str, bytes, bool]]:
    out = [(f"truncated to {int(f * 100)} %", data[:max(1, int(len(data) * f))], True) for f in TRUNCATE_AT]
    for k in range(FLIPS):
        b = bytearray(data)
        for pos in rng.integers(0, len(b), 24):
            b[pos] ^= 1 << int(rng.integers(0, 8))
        out.append((f"bit flips #{k}", bytes(b), False))
    return out


KINDS = ["ros1-bag", "ros2-sqlite3-dir", "ros2-db3", "ros2-mcap", "foxglove-mcap", "tum-folder"]


@pytest.mark.parametrize("kind", KINDS)
def test_damaged_logs_end_in_one_line_errors(kind, tmp_path, capsys):
    rng = np.random.default_rng(sum(map(ord, kind)))
    src_root = tmp_path / "clean"
    src_root.mkdir()
    src, targets, extra = _make(kind, src_root)
    # the clean log ingests: the damage below is what fails
    assert main(["ingest", str(src), "--out", str(tmp_path / "ok"), *extra]) == 0, capsys.readouterr().err
    capsys.readouterr()
    for t_i, target in enumerate(targets):
        data = target.read_bytes()
        for j, (label, blob, must_fail) in enumerate(_mutants(data, rng)):
            work = tmp_path / f"m{t_i}_{j}"
            shutil.copytree(src_root, work)
            damaged = work / target.relative_to(src_root)
            damaged.write_bytes(blob)
            inp = work / src.relative_to(src_root)
            what = f"{kind} {target.name} {label}"
            # Text files of a folder can lose lines and stay valid: only binary logs must be refused.
            strict = must_fail and kind != "tum-folder"
            _check(capsys, ["info", str(inp)], False, f"info {what}")
            _check(capsys, ["ingest", str(inp), "--out", str(work / "out"), *extra], strict, f"ingest {what}", work / "out")
            shutil.rmtree(work)
