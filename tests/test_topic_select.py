"""Automatic topic choice for common camera drivers, overrides, ambiguity and missing topics."""

import pytest

from lookaround_cli.errors import InputError
from lookaround_cli.io.messages import (
    KIND_CAMERA_INFO, KIND_COMPRESSED, KIND_IMAGE, KIND_ODOMETRY, KIND_TF, KIND_TF_STATIC, TopicInfo,
)
from lookaround_cli.io.topic_select import TopicOverrides, choose_topics

IMG, CIMG, INFO = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/CameraInfo"


def T(name, kind, enc=None, w=640, h=480, msgtype=None, count=100, frame="cam"):
    mt = msgtype or {KIND_IMAGE: IMG, KIND_COMPRESSED: CIMG, KIND_CAMERA_INFO: INFO}.get(kind, "x/msg/Y")
    return TopicInfo(name, mt, kind, count, 0, 10**9, enc, frame, w, h)


TF = [T("/tf", KIND_TF, msgtype="tf2_msgs/msg/TFMessage"), T("/tf_static", KIND_TF_STATIC, msgtype="tf2_msgs/msg/TFMessage", count=1)]


def test_realsense_prefers_aligned_depth_and_raw_colour():
    topics = [
        T("/camera/color/image_raw", KIND_IMAGE, "rgb8"),
        T("/camera/color/image_raw/compressed", KIND_COMPRESSED, "jpeg"),
        T("/camera/color/camera_info", KIND_CAMERA_INFO),
        T("/camera/depth/image_rect_raw", KIND_IMAGE, "16UC1", 848, 480),
        T("/camera/depth/camera_info", KIND_CAMERA_INFO, w=848),
        T("/camera/aligned_depth_to_color/image_raw", KIND_IMAGE, "16UC1"),
        T("/camera/aligned_depth_to_color/camera_info", KIND_CAMERA_INFO),
        T("/camera/infra1/image_rect_raw", KIND_IMAGE, "mono8", 848, 480),
        *TF,
    ]
    c = choose_topics(topics)
    assert (c.rgb, c.depth, c.info, c.pose_source) == (
        "/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw", "/camera/color/camera_info", "tf")


def test_azure_kinect_and_zed_naming():
    ak = [T("/rgb/image_raw", KIND_IMAGE, "bgra8", 1280, 720), T("/rgb/camera_info", KIND_CAMERA_INFO, w=1280, h=720),
          T("/depth/image_raw", KIND_IMAGE, "16UC1", 640, 576), T("/depth/camera_info", KIND_CAMERA_INFO, w=640, h=576),
          T("/depth_to_rgb/image_raw", KIND_IMAGE, "16UC1", 1280, 720), T("/ir/image_raw", KIND_IMAGE, "16UC1", 640, 576), *TF]
    c = choose_topics(ak)
    assert (c.rgb, c.depth, c.info) == ("/rgb/image_raw", "/depth_to_rgb/image_raw", "/rgb/camera_info")
    zed = [T("/zed/zed_node/rgb/image_rect_color", KIND_IMAGE, "bgra8"), T("/zed/zed_node/rgb/camera_info", KIND_CAMERA_INFO),
           T("/zed/zed_node/left/image_rect_color", KIND_IMAGE, "bgra8"), T("/zed/zed_node/left/camera_info", KIND_CAMERA_INFO),
           T("/zed/zed_node/depth/depth_registered", KIND_IMAGE, "32FC1"), T("/zed/zed_node/depth/camera_info", KIND_CAMERA_INFO),
           T("/zed/zed_node/odom", KIND_ODOMETRY, msgtype="nav_msgs/msg/Odometry")]
    c = choose_topics(zed)
    assert (c.rgb, c.depth, c.info, c.pose_source) == (
        "/zed/zed_node/rgb/image_rect_color", "/zed/zed_node/depth/depth_registered", "/zed/zed_node/rgb/camera_info",
        "/zed/zed_node/odom")


def test_ambiguous_colour_is_refused_with_candidates():
    topics = [T("/cam_a/color/image_raw", KIND_IMAGE, "rgb8"), T("/cam_b/color/image_raw", KIND_IMAGE, "rgb8"),
              T("/cam_a/aligned_depth_to_color/image_raw", KIND_IMAGE, "16UC1"), *TF]
    with pytest.raises(InputError, match=r"cam_a/color/image_raw, /cam_b/color/image_raw.*topics\.rgb"):
        choose_topics(topics)
    c = choose_topics(topics, TopicOverrides(rgb="/cam_b/color/image_raw"))
    assert c.rgb == "/cam_b/color/image_raw"


def test_missing_topics_and_bad_override():
    with pytest.raises(InputError, match="no image topics"):
        choose_topics(TF)
    with pytest.raises(InputError, match="no depth"):
        choose_topics([T("/rgb", KIND_IMAGE, "rgb8"), *TF])
    with pytest.raises(InputError, match="no pose source"):
        choose_topics([T("/rgb", KIND_IMAGE, "rgb8"), T("/depth", KIND_IMAGE, "32FC1")])
    with pytest.raises(InputError, match="'/nope' is not a topic"):
        choose_topics([T("/rgb", KIND_IMAGE, "rgb8"), T("/depth", KIND_IMAGE, "32FC1"), *TF], TopicOverrides(depth="/nope"))


def test_topic_map_file(tmp_path):
    p = tmp_path / "map.yaml"
    p.write_text("rgb: /a\n# comment\ndepth_topic: /b\npose: /odom\n")
    ov = TopicOverrides.from_file(p)
    assert (ov.rgb, ov.depth, ov.pose_source) == ("/a", "/b", "/odom")
    p.write_text("colour_topics: /a\n")
    with pytest.raises(InputError, match="unknown key"):
        TopicOverrides.from_file(p)
