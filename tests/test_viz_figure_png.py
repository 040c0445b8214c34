"""viz.figure_png: the one PNG writer of the map and exploration pictures."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lookaround_cli.io.dataset import read_rgb
from lookaround_cli.viz.figure_png import save_figure_png


def test_figure_written_as_png(tmp_path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1))
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(np.zeros((10, 20, 3)), aspect="auto")
    ax.axis("off")
    path = save_figure_png(fig, tmp_path / "f.png")
    assert path == tmp_path / "f.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = read_rgb(path)
    assert img.shape == (132, 242, 3)  # 2 x 1 in at 110 dpi, plus the tight box's 0.1 in pad on each side
    assert int(img[11:-11, 11:-11].max()) == 0 and int(img[:5].min()) == 255  # the black image in a white pad
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png"]  # no temporary file left
