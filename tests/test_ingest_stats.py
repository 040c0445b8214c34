"""Ingest statistics: the millimetre path gives the metre path's depth figures exactly."""

import numpy as np

from lookaround_cli.io.ingest_stats import IngestStats


def test_depth_mm_statistics_equal_those_of_the_metres_it_stands_for():
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 65536, (48, 64)).astype(np.uint16) for _ in range(3)]
    frames.append(np.zeros((48, 64), np.uint16))  # no valid depth: no effect
    extremes = np.zeros((8, 8), np.uint16)
    extremes[0, 4], extremes[4, 0], extremes[4, 4] = 65535, 1, 7  # on the sampled grid (every 4th pixel)
    frames.append(extremes)
    by_m, by_mm = IngestStats(), IngestStats()
    for k, mm in enumerate(frames):
        T = np.eye(4)
        T[0, 3] = k
        by_m.add_frame(k, T, mm.astype(np.float32) * np.float32(1e-3), episode="e")
        by_mm.add_frame(k, T, episode="e", depth_mm=mm)
    a, b = by_m.finish().to_dict(), by_mm.finish().to_dict()
    assert a == b
    assert a["depth_min_m"] == float(np.float32(1) * np.float32(1e-3)) and a["depth_max_m"] == float(np.float32(65535) * np.float32(1e-3))
    assert a["written"] == 5 and a["path_length_m"] == 4.0
    assert np.array_equal(by_m._hist, by_mm._hist) and by_mm._hist.sum() > 0
