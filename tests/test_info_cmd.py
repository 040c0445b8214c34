"""``lookaround info`` on logs (topics, counts, rates, what ingest picks) and on datasets."""

from __future__ import annotations

from test_ingest_logs import W, H, INTR, T0, S, colour, write_ros_log  # noqa: F401

from lookaround_cli.cli.app import main


def test_info_on_a_log_lists_topics_rates_and_choice(tmp_path, capsys):
    write_ros_log(tmp_path / "bag", n=10)
    assert main(["info", str(tmp_path / "bag")]) == 0
    out = " ".join(capsys.readouterr().err.split())
    for topic in ("/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw", "/camera/color/camera_info", "/tf_static"):
        assert topic in out
    assert "colour" in out and "depth" in out and "camera info" in out
    assert "10.0" in out  # 10 Hz images
    assert "ingest would use" in out


def test_info_on_an_ambiguous_log_says_how_to_choose(tmp_path, capsys):
    from lookaround_cli.io.rosbag_writer import RosLogWriter
    import numpy as np

    with RosLogWriter(tmp_path / "bag") as w:
        for cam in ("a", "b"):
            w.write_image(f"/cam_{cam}/color/image_raw", T0, "x", colour(0), "rgb8")
        w.write_image("/cam_a/aligned_depth_to_color/image_raw", T0, "x", np.ones((H, W), np.uint16), "16UC1")
        w.write_tf(T0, [("odom", "x", np.eye(4))])
    assert main(["info", str(tmp_path / "bag")]) == 0
    out = " ".join(capsys.readouterr().err.split())
    assert "could not choose" in out and "--rgb-topic" in out


def test_info_on_a_dataset(tmp_path, capsys):
    write_ros_log(tmp_path / "bag", n=10)
    assert main(["ingest", str(tmp_path / "bag"), "--out", str(tmp_path / "ds")]) == 0
    capsys.readouterr()
    assert main(["info", str(tmp_path / "ds")]) == 0
    out = " ".join(capsys.readouterr().err.split() + capsys.readouterr().out.split())
    assert "10" in out


def test_info_on_missing_path(tmp_path, capsys):
    assert main(["info", str(tmp_path / "nope")]) != 0
    assert "no such file" in capsys.readouterr().err


def test_error_messages_keep_brackets(tmp_path, capsys):
    # Error text is printed verbatim (no rich markup), so 'pip install x[y]' hints survive.
    assert main(["ingest", str(tmp_path / "a[b].bag"), "--out", str(tmp_path / "o")]) != 0
    assert "a[b].bag" in capsys.readouterr().err
