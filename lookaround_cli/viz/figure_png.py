"""Saving a Matplotlib figure as a PNG file, written atomically (the map and exploration pictures)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from lookaround_cli.io.atomic import write_bytes_atomic


def save_figure_png(fig: Any, path: Path | str) -> Path:
    """Render a figure (a ``matplotlib.figure.Figure``) with the Agg backend to ``path`` as PNG.

    The figure gets an Agg canvas (figures made with ``Figure()`` need none from pyplot), is drawn
    at 110 dpi with a tight bounding box and written atomically.

    Returns:
        ``path``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    write_bytes_atomic(path, buf.getvalue())
    return Path(path)
