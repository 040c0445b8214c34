"""Colour/depth pairing by stamp: nearest within tolerance, unmatched dropped and counted."""

from lookaround_cli.io.messages import ImageMsg
from lookaround_cli.io.pairing import StampPairer

MS = 1_000_000


def img(topic: str, stamp_ms: float) -> ImageMsg:
    return ImageMsg(topic, int(stamp_ms * MS), int(stamp_ms * MS), "cam", False, "rgb8", b"")


def run(colour_ms, depth_ms, tol_ms=5.0, interleave=True):
    p = StampPairer(int(tol_ms * MS))
    pairs = []
    events = sorted([("c", t) for t in colour_ms] + [("d", t) for t in depth_ms], key=lambda e: e[1]) if interleave else \
        [("c", t) for t in colour_ms] + [("d", t) for t in depth_ms]
    for kind, t in events:
        it = p.push_colour(img("c", t)) if kind == "c" else p.push_depth(img("d", t))
        pairs += [(c.stamp_ns // MS, d.stamp_ns // MS) for c, d in it]
    pairs += [(c.stamp_ns // MS, d.stamp_ns // MS) for c, d in p.finish()]
    return pairs, p.dropped


def test_exact_and_near_matches_and_drops():
    pairs, dropped = run([0, 33, 66, 100, 133], [1, 34, 80, 99, 200])
    assert pairs == [(0, 1), (33, 34), (100, 99)]
    assert dropped["colour without depth within tolerance"] == 2  # 66 (80 is 14 ms away) and 133
    assert dropped["depth without colour"] == 2  # 80, 200


def test_nearest_depth_wins_and_each_depth_used_once():
    pairs, _ = run([10, 12], [11, 13, 14], tol_ms=3)
    assert pairs == [(10, 11), (12, 13)]


def test_depth_arriving_late_in_log_order_still_pairs():
    # All colour first, then all depth (a bag recorded with a depth backlog).
    pairs, dropped = run([0, 33, 66], [0, 33, 66], interleave=False)
    assert pairs == [(0, 0), (33, 33), (66, 66)]
    assert not dropped


def test_unmatched_never_shifted_to_a_far_depth():
    pairs, dropped = run([0, 100], [50])
    assert pairs == []
    assert dropped["colour without depth within tolerance"] == 2
