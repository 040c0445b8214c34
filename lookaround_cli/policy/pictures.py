"""Pictures of exploration: an episode's maps with path and goals, traces, training curves."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lookaround_cli.policy.state import ExplorationMap
from lookaround_cli.viz.figure_png import save_figure_png


def observation_picture(obs: np.ndarray, scale: int = 3) -> np.ndarray:
    """A (C, S, S) observation as one RGB picture (S*scale, S*scale, 3), north up.

    Unknown grey, explored white, obstacles black, detected objects green, disagreement red (its
    intensity), the robot's path and heading blue.
    """
    dis, exp, obst, objs, agent = (obs[i].astype(np.float32) / 255.0 for i in range(5))
    img = np.full(obs.shape[1:] + (3,), 0.55, np.float32)
    img = img * (1 - exp[..., None]) + exp[..., None] * 1.0
    img[objs > 0] = (0.55, 0.85, 0.55)
    d = dis[..., None]
    img = img * (1 - d) + d * np.array([0.9, 0.1, 0.1])
    img[obst > 0] = 0.0
    img[agent > 0.3] = (0.2, 0.4, 1.0)
    img[agent > 0.9] = (0.0, 0.0, 0.8)
    out = np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8)
    return np.repeat(np.repeat(out, scale, axis=0), scale, axis=1)


def _explored_extent(m: ExplorationMap, pad_m: float = 0.5) -> tuple[float, float, float, float]:
    g = m.grid
    ys, xs = np.nonzero(g.explored)
    if not len(xs):
        x, y = (m.trajectory[0][:2] if m.trajectory else (0.0, 0.0))
        return x - 2, x + 2, y - 2, y + 2
    x0 = g.origin[0] + xs.min() * g.cell_m - pad_m
    x1 = g.origin[0] + (xs.max() + 1) * g.cell_m + pad_m
    y0 = g.origin[1] + ys.min() * g.cell_m - pad_m
    y1 = g.origin[1] + (ys.max() + 1) * g.cell_m + pad_m
    return x0, x1, y0, y1


def save_episode_picture(m: ExplorationMap, goals: Sequence[tuple[np.ndarray | None, tuple[float, float]]], path: Path | str,
                         title: str) -> Path:
    """Two panels: the explored/obstacle map with the path and the goals, and the final disagreement map.

    Args:
        m: the episode's maps.
        goals: ``(goal (2,) or None, decision position (x, y))`` per decision point.
        path: output PNG.
        title: figure title.
    """
    from matplotlib.figure import Figure

    g = m.grid
    fig = Figure(figsize=(12.5, 5.6))
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    ext = (g.origin[0], g.origin[0] + g.shape[1] * g.cell_m, g.origin[1], g.origin[1] + g.shape[0] * g.cell_m)
    img = np.full(g.shape + (3,), 0.6)
    img[g.explored] = 1.0
    img[g.obstacle & g.explored] = 0.0
    img[g.collision] = (0.8, 0.0, 0.0)
    ax1.imshow(img, origin="lower", extent=ext, interpolation="nearest")
    dm = m.disagreement_on_grid()
    vals = np.ma.masked_where(dm.values <= 0, dm.values)
    im2 = ax2.imshow(img * 0.35 + 0.65, origin="lower", extent=ext, interpolation="nearest")
    im2 = ax2.imshow(vals, origin="lower", extent=ext, cmap="magma", vmin=0.0,
                     vmax=max(float(dm.values.max()), 1e-6), interpolation="nearest")
    tr = np.asarray(m.trajectory) if m.trajectory else np.zeros((0, 3))
    for ax in (ax1, ax2):
        if len(tr):
            ax.plot(tr[:, 0], tr[:, 1], "-", color="#1f77b4", lw=1.2, label="path")
            ax.plot(tr[:1, 0], tr[:1, 1], "o", color="#2ca02c", ms=6, label="start")
            ax.plot(tr[-1:, 0], tr[-1:, 1], "s", color="#1f77b4", ms=5, label="end")
    for k, (goal, at) in enumerate(goals):
        if goal is None:
            continue
        ax1.annotate("", xy=(goal[0], goal[1]), xytext=(at[0], at[1]),
                     arrowprops=dict(arrowstyle="->", color="#d62728", lw=0.8, alpha=0.7))
        ax1.plot([goal[0]], [goal[1]], "x", color="#d62728", ms=6)
        ax1.text(goal[0], goal[1], str(k + 1), fontsize=6, color="#d62728")
    x0, x1, y0, y1 = _explored_extent(m)
    for gl, _ in goals:
        if gl is not None:
            x0, x1, y0, y1 = min(x0, gl[0] - 0.3), max(x1, gl[0] + 0.3), min(y0, gl[1] - 0.3), max(y1, gl[1] + 0.3)
    for ax, t in ((ax1, "explored map (robot's depth), path and goals"),
                  (ax2, f"disagreement map, total {m.disagreement_total():.0f} (cell sum, nats)")):
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("world x (m)")
        ax.set_ylabel("world y (m)")
        ax.set_title(t, fontsize=9)
    ax1.legend(loc="upper right", fontsize=7)
    fig.colorbar(im2, ax=ax2, label="sum of instance entropies per cell (nats)", shrink=0.8)
    fig.suptitle(title, fontsize=10)
    return save_figure_png(fig, path)


def save_trace_picture(trace: Sequence[dict], decisions: Sequence[int], path: Path | str, title: str) -> Path:
    """Disagreement total and explored area over the steps, decision points marked.

    Args:
        trace: per-step rows with ``step``, ``disagreement``, ``explored_m2``.
        decisions: steps at which goals were chosen.
        path: output PNG.
        title: figure title.
    """
    from matplotlib.figure import Figure

    steps = np.array([r["step"] for r in trace])
    fig = Figure(figsize=(7.5, 4.0))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(steps, [r["disagreement"] for r in trace], color="#d62728", label="disagreement (sum of H_t)")
    ax.set_xlabel("step")
    ax.set_ylabel("sum of the disagreement map (nats x cells)", color="#d62728")
    for d in decisions:
        ax.axvline(d, color="#999999", lw=0.4, alpha=0.5)
    ax2 = ax.twinx()
    ax2.plot(steps, [r["explored_m2"] for r in trace], color="#1f77b4", label="explored (m^2)")
    ax2.set_ylabel("explored area (m^2)", color="#1f77b4")
    ax.set_title(title + " (grey lines: goal decisions)", fontsize=9)
    return save_figure_png(fig, path)


def _smooth(y: np.ndarray, k: int) -> np.ndarray:
    if len(y) < 2 or k <= 1:
        return y
    k = min(k, len(y))
    c = np.cumsum(np.insert(y.astype(np.float64), 0, 0.0))
    head = c[1:k] / np.arange(1, k)
    return np.concatenate([head, (c[k:] - c[:-k]) / k])


def save_reward_curve(rows: Sequence[dict], path: Path | str, title: str, window: int = 10) -> Path:
    """Training curve: episode return and final disagreement against environment steps.

    Args:
        rows: one per finished episode with ``frames`` (cumulative steps), ``return`` and
            ``disagreement`` (final sum of the map).
        path: output PNG.
        title: figure title.
        window: moving-average window (episodes).
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    if rows:
        x = np.array([r["frames"] for r in rows], float)
        ret = np.array([r["return"] for r in rows], float)
        ax.plot(x, ret, ".", color="#d62728", alpha=0.3, ms=3)
        ax.plot(x, _smooth(ret, window), "-", color="#d62728", label=f"episode return ({window}-episode mean)")
        ax2 = ax.twinx()
        dis = np.array([r.get("explored_m2", np.nan) for r in rows], float)
        ax2.plot(x, _smooth(dis, window), "-", color="#1f77b4", alpha=0.7, label="explored m^2 (mean)")
        ax2.set_ylabel("explored area at episode end (m^2)", color="#1f77b4")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return (reward units)", color="#d62728")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title, fontsize=9)
    return save_figure_png(fig, path)
