"""``actions.png``: per stage, the demonstration's cloud coloured by place and, beside it, the
input cloud (table frame, from above) with each point coloured by its best match in the demo,
the table grey, the chosen points marked with their names and scores."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ugm._atomic import write_atomic

__all__ = ["draw_actions"]


DRAWN = 5000
"""Points drawn per cloud (and matched for their colour)."""


def _some(n: int, most: int, rng: np.random.Generator) -> np.ndarray:
    return np.sort(rng.choice(n, most, replace=False)) if n > most else np.arange(n)


def place_colours(points: np.ndarray) -> np.ndarray:
    """(N, 3) RGB in [0, 1] of a cloud's places: red = x, green = y across its box, blue = up."""
    from ugm.garments import template_colors

    low, high = points.min(axis=0), points.max(axis=0)
    unit = 2.0 * (points - low) / np.maximum(high - low, 1e-9) - 1.0  # (N, 3) in [-1, 1]
    return template_colors(unit)


def nearest_feature(query: np.ndarray, reference: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """(N,) int64 index of each ``query`` feature's most similar ``reference`` feature (cosine,
    unit features (N, D) and (M, D)), a chunk of rows at a time."""
    out = np.empty(len(query), dtype=np.int64)
    for start in range(0, len(query), chunk):
        out[start : start + chunk] = np.argmax(query[start : start + chunk] @ reference.T, axis=1)
    return out


def draw_actions(actions, policy, path: str | os.PathLike) -> Path:
    """Draws ``actions`` (an ``Actions``) with ``policy`` (the ``OursPolicy`` that chose them)
    to ``path`` (PNG), atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(0)
    shown = _some(len(actions.sample_table), DRAWN, rng)  # the picture needs no more
    cloud = actions.sample_table[shown]
    cloud_features = policy.cloud_features(actions.sample_table)[shown]  # as chosen with
    rows = len(actions.stages)
    fig, axes = plt.subplots(rows, 2, figsize=(10, 5 * rows), squeeze=False)
    for r, stage in enumerate(actions.stages):
        k = next(i for i, s in enumerate(policy.demos.demos[0].stages) if s.name == stage.name)
        demo = policy.demos.demos[0].stages[k]
        some = _some(len(demo.points), DRAWN, rng)
        colours = place_colours(demo.points[some])
        best = nearest_feature(cloud_features, policy.demo_features(0, k)[some])
        left, right = axes[r]
        _scatter(left, demo.points[some], colours)
        _mark(left, demo.points[demo.indices], demo.point_names, None)
        left.set_title(f"demo of {actions.task}, {stage.name}: coloured by place", fontsize=9)
        if len(actions.table_xy):
            right.scatter(*actions.table_xy.T, s=1, c="0.85", linewidths=0)
        _scatter(right, cloud, colours[best])
        _mark(right, stage.points_table, stage.point_names, stage.scores)
        low = actions.sample_table[:, :2].min(axis=0) - 0.1
        high = actions.sample_table[:, :2].max(axis=0) + 0.1
        right.set_xlim(low[0], high[0])
        right.set_ylim(low[1], high[1])
        right.set_title(
            f"{Path(actions.cloud).name}, {stage.name}: table frame, coloured by match in the demo",
            fontsize=9,
        )
    fig.tight_layout()
    path = Path(path)
    write_atomic(path, lambda f: fig.savefig(f, format="png", dpi=100))
    plt.close(fig)
    return path


def _scatter(ax, points: np.ndarray, colours: np.ndarray) -> None:
    order = np.argsort(points[:, 2])  # the top layer last
    ax.scatter(points[order, 0], points[order, 1], s=2, c=colours[order], linewidths=0)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _mark(ax, points: np.ndarray, names, scores) -> None:
    ax.scatter(points[:, 0], points[:, 1], s=90, facecolors="none", edgecolors="k", linewidths=1.5)
    for i, (name, p) in enumerate(zip(names, points, strict=True)):
        label = name if scores is None else f"{name} {scores[i]:.2f}"
        ax.annotate(label, p[:2], xytext=(4, 4), textcoords="offset points", fontsize=7)
