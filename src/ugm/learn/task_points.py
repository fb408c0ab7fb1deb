"""How well a descriptor finds a task's functional points on held-out garments.

For each held-out self-play state (a garment of the test split in a state the simulator put it
in, with the camera's traced points) and each point of each stage of the task (a keypoint, or a
place between two: ``Stage.points``), the chosen point is the observed point most similar to
the demonstrations' mean feature there (as the ``ours`` policy chooses); its error is the
distance, on the garment laid flat, from where that observed point lies to the point's true
place. ``oracle`` is the floor: the nearest observed point whose vertex the camera sees.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ugm.tasks.task import flat_xy

__all__ = ["evaluate_task_points", "task_points_picture", "task_points_table"]

ACCURACY_CM = (2, 5)


def evaluate_task_points(
    policies: dict, stages, shards: list, *, progress: bool = True
) -> tuple[dict[str, float], list[dict]]:
    """Errors of each policy's chosen points, and of the oracle, on every state of ``shards``.

    Args:
        policies: name -> an ``OursPolicy`` (its demos' mean features, its descriptor).
        stages: the task's stages for the shards' category.
        shards: held-out self-play shards.

    Returns:
        Metrics ``{"<method>/mean_error_cm", "<method>/acc_2cm", "<method>/acc_5cm"}`` over every
        query and ``"<method>/<stage>/<point>/mean_error_cm"`` per point, for each policy name
        and ``oracle``, with ``"queries"``; and one record per (shard, state): its ``points``
        (N, 3) and per method the chosen (S, P) indices and (S, P) errors in m, with the
        oracle's indices and the (S, P, 2) true flat places.
    """
    queries = {name: [p.query(k, s) for k, s in enumerate(stages)] for name, p in policies.items()}
    records = []
    states = [(shard, s) for shard in shards for s in range(shard.num_states)]
    for shard, state in tqdm(states, desc="task points", unit="state", disable=not progress):
        garment, points = shard.garment, shard.points[state]
        flat = shard.flat_points(state)[:, :2].astype(np.float64)  # (N, 2)
        seen = shard.visible[state][shard.vertex_ids[state]]  # (N,) traced vertex visible
        truth = np.stack([[flat_xy(ref, garment) for ref in s.points.values()] for s in stages])
        record = {"shard": shard, "state": state, "points": points, "truth": truth}
        for name, policy in policies.items():
            features = policy.descriptor.features(points)  # (N, D)
            chosen = np.stack([(q @ features.T).argmax(-1) for q in queries[name]])  # (S, P)
            record[name] = (chosen, np.linalg.norm(flat[chosen] - truth, axis=-1))
        candidates = np.flatnonzero(seen) if seen.any() else np.arange(len(points))
        d = np.linalg.norm(flat[candidates][None, None] - truth[:, :, None], axis=-1)
        best = candidates[d.argmin(-1)]  # (S, P)
        record["oracle"] = (best, np.linalg.norm(flat[best] - truth, axis=-1))
        records.append(record)
    metrics: dict[str, float] = {"queries": len(records) * sum(len(s.points) for s in stages)}
    for name in (*policies, "oracle"):
        errors_cm = 100 * np.stack([r[name][1] for r in records])  # (R, S, P)
        metrics[f"{name}/mean_error_cm"] = float(errors_cm.mean())
        for cm in ACCURACY_CM:
            metrics[f"{name}/acc_{cm}cm"] = float((errors_cm <= cm).mean())
        for k, stage in enumerate(stages):
            for i, point in enumerate(stage.point_names):
                key = f"{name}/{stage.name}/{point}/mean_error_cm"
                metrics[key] = float(errors_cm[:, k, i].mean())
    return metrics, records


def task_points_table(metrics: dict[str, float], stages, methods: tuple[str, ...]) -> str:
    """A Markdown table: per stage point (and over all), each method's mean error in cm."""
    header = "| stage | point | place | " + " | ".join(f"{m} (cm)" for m in methods) + " |"
    lines = [header, "|---|---|---|" + "---|" * len(methods)]
    for stage in stages:
        for point, ref in stage.points.items():
            cells = [f"{metrics[f'{m}/{stage.name}/{point}/mean_error_cm']:.2f}" for m in methods]
            lines.append(f"| {stage.name} | {point} | {ref} | " + " | ".join(cells) + " |")
    cells = [f"{metrics[f'{m}/mean_error_cm']:.2f}" for m in methods]
    lines.append("| all | | | " + " | ".join(cells) + " |")
    for cm in ACCURACY_CM:
        cells = [f"{100 * metrics[f'{m}/acc_{cm}cm']:.0f}%" for m in methods]
        lines.append(f"| within {cm} cm | | | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def task_points_picture(
    records: list[dict], stages, path: str | os.PathLike, *, methods: tuple[str, ...], rows: int = 4
) -> Path:
    """Held-out clouds from above (grey), one row each (the first ``rows``), one column per
    method: its chosen points (filled, one colour per functional point) and, with the same
    colour, the oracle's point at the true place (ring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = records[:rows]
    names = [f"{s.name}/{p}" for s in stages for p in s.point_names]
    colours = plt.get_cmap("tab10" if len(names) <= 10 else "tab20")(np.arange(len(names)))
    fig, axes = plt.subplots(
        len(shown), len(methods), figsize=(4 * len(methods), 4 * len(shown)), squeeze=False
    )
    for row, record in zip(axes, shown, strict=True):
        points = record["points"]
        truth = points[record["oracle"][0].ravel()]
        for ax, method in zip(row, methods, strict=True):
            chosen, errors = record[method]
            picked = points[chosen.ravel()]
            ax.scatter(points[:, 0], points[:, 1], s=1, c="0.8")
            ax.scatter(truth[:, 0], truth[:, 1], s=90, facecolors="none", edgecolors=colours)
            ax.scatter(picked[:, 0], picked[:, 1], s=25, c=colours)
            for a, b, colour in zip(picked, truth, colours, strict=True):
                ax.plot([a[0], b[0]], [a[1], b[1]], c=colour, lw=0.8)
            ax.set_title(
                f"{method}: garment {record['shard'].garment.seed}, state {record['state']}, "
                f"{100 * errors.mean():.1f} cm",
                fontsize=8,
            )
            ax.set_aspect("equal")
            ax.set_axis_off()
    handles = [
        plt.Line2D([], [], ls="", marker="o", c=c, label=n)
        for n, c in zip(names, colours, strict=True)
    ]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(names), 6), fontsize=7)
    fig.suptitle("dot: chosen point; ring: its true place (the nearest point seen)", fontsize=9)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
