"""TF tree: static/dynamic chains, interpolation, no extrapolation, disconnected trees."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lookaround_cli.geometry.se3 import from_quat_trans, invert, make_transform
from lookaround_cli.geometry.tf_tree import TfLookupError, TfTree

S = 1_000_000_000


def rz(deg: float, t=(0, 0, 0)) -> np.ndarray:
    return make_transform(Rotation.from_euler("z", deg, degrees=True).as_matrix(), np.array(t, float))


def test_static_and_dynamic_chain_interpolates_linearly_and_by_slerp():
    tf = TfTree()
    tf.add("map", "odom", rz(0, (1, 0, 0)), 0, static=True)
    tf.add("odom", "base_link", rz(0, (0, 0, 0)), 10 * S, static=False)
    tf.add("odom", "base_link", rz(90, (2, 0, 0)), 12 * S, static=False)
    cam = make_transform(np.eye(3), np.array([0.1, 0, 0.5]))
    tf.add("base_link", "camera", cam, 0, static=True)
    T = tf.lookup("map", "camera", 11 * S)
    expected = rz(0, (1, 0, 0)) @ rz(45, (1, 0, 0)) @ cam
    np.testing.assert_allclose(T, expected, atol=1e-12)
    # Exact sample stamps give the samples.
    np.testing.assert_allclose(tf.lookup("odom", "base_link", 12 * S), rz(90, (2, 0, 0)), atol=1e-12)
    # Inverse direction.
    np.testing.assert_allclose(tf.lookup("camera", "map", 11 * S), invert(expected), atol=1e-12)
    assert tf.span("camera") == (10 * S, 12 * S)
    assert tf.root("camera") == "map"


def test_never_extrapolates_dynamic_edges_but_static_holds_forever():
    tf = TfTree()
    tf.add("odom", "base", rz(0), 10 * S, static=False)
    tf.add("odom", "base", rz(10), 11 * S, static=False)
    tf.add("base", "cam", rz(5), 0, static=True)
    with pytest.raises(TfLookupError, match="outside"):
        tf.lookup("odom", "cam", 12 * S)
    with pytest.raises(TfLookupError, match="outside"):
        tf.lookup("odom", "cam", 9 * S)
    # Static-only path: any time.
    np.testing.assert_allclose(tf.lookup("base", "cam", 10**18), rz(5))


def test_disconnected_and_unknown_frames_are_reported():
    tf = TfTree()
    tf.add("map", "a", rz(0), 0, static=True)
    tf.add("odom", "b", rz(0), 0, static=True)
    with pytest.raises(TfLookupError, match="not connected"):
        tf.lookup("map", "b", 0)
    with pytest.raises(TfLookupError, match="never appears"):
        tf.lookup("map", "nope", 0)


def test_unsorted_samples_and_leading_slash_and_conflicts():
    tf = TfTree()
    q = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_quat()
    T1 = from_quat_trans(q, [1, 2, 3])
    tf.add("/world", "/body", T1, 20 * S, static=False)
    tf.add("world", "body", rz(0), 10 * S, static=False)
    np.testing.assert_allclose(tf.lookup("world", "body", 20 * S), T1)
    tf.add("other", "body", rz(0), 15 * S, static=False)
    assert "body" in tf.conflicts
    # Gap check.
    gap = TfTree(max_gap_ns=S)
    gap.add("w", "b", rz(0), 0, static=False)
    gap.add("w", "b", rz(0), 5 * S, static=False)
    with pytest.raises(TfLookupError, match="gap"):
        gap.lookup("w", "b", 2 * S)


def test_quaternion_conversion_matches_scipy_for_unnormalised_input():
    rng = np.random.default_rng(0)
    for _ in range(50):
        q, t = rng.normal(size=4) * 3, rng.normal(size=3)
        T = from_quat_trans(q, t)
        np.testing.assert_allclose(T[:3, :3], Rotation.from_quat(q / np.linalg.norm(q)).as_matrix(), atol=1e-12)
        np.testing.assert_allclose(T[:3, 3], t)
    with pytest.raises(ValueError):
        from_quat_trans([0, 0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError):
        from_quat_trans([np.nan, 0, 0, 1], [0, 0, 0])


def test_lookup_slerp_matches_scipy_for_small_large_and_half_turn_rotations():
    """The plain-float slerp of a dynamic edge gives scipy's ``Slerp`` rotation to 1e-12."""
    from scipy.spatial.transform import Slerp

    rng = np.random.default_rng(3)
    starts = Rotation.random(300, random_state=4)
    scales = rng.choice([1e-9, 1e-4, 0.05, 1.0, 3.0, np.pi - 1e-7], size=300)
    axes = rng.normal(size=(300, 3))
    rel = Rotation.from_rotvec(axes / np.linalg.norm(axes, axis=1, keepdims=True) * scales[:, None])
    for k in range(300):
        R = np.stack([starts[k].as_matrix(), (starts[k] * rel[k]).as_matrix()])
        tf = TfTree()
        tf.add("odom", "base", make_transform(R[0], np.array([0.0, 1.0, 2.0])), 10 * S, static=False)
        tf.add("odom", "base", make_transform(R[1], np.array([1.0, 3.0, 2.0])), 11 * S, static=False)
        a = float(rng.random())
        T = tf.lookup("odom", "base", 10 * S + int(a * S))
        a = int(a * S) / S
        expected = Slerp([0.0, 1.0], Rotation.from_matrix(R))([a]).as_matrix()[0]
        np.testing.assert_allclose(T[:3, :3], expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(T[:3, 3], [a, 1 + 2 * a, 2.0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), rtol=0, atol=1e-12)
