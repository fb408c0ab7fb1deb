"""Demonstrations: for each stage of a task, an observation and the demonstrated action points as
indices into it, recorded in the simulator on a demo garment with its ground-truth keypoints.

A set of one demo drives the ``ours`` policy; a few-shot set (<= 5 demos on different garments
and states) is what few-shot adaptation trains on. Files are ``.npz`` (no pickle), written
atomically.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ugm.tasks._io import write_npz
from ugm.tasks.policies import OraclePolicy
from ugm.tasks.task import Episodes, Task, flat_xy

__all__ = ["Demo", "DemoSet", "DemoStage", "record_demos"]

FORMAT_VERSION = 1
MAX_SHOTS = 5


@dataclass
class DemoStage:
    """One stage of a demonstration.

    Attributes:
        name: the task's stage name.
        point_names: the stage's point names, in order.
        points: (N, 3) float32 the observation, metres.
        vertex_ids: (N,) int64 the mesh vertex each observed point traces to.
        indices: (P,) int64 the demonstrated points, indices into ``points``.
        errors: (P,) float32 how far (m, on the flat garment) each demonstrated point's vertex
            lies from its ground-truth place (large where the place was hidden).
    """

    name: str
    point_names: tuple[str, ...]
    points: np.ndarray
    vertex_ids: np.ndarray
    indices: np.ndarray
    errors: np.ndarray


@dataclass
class Demo:
    """One demonstration: a garment, its initial state kind and the recorded stages."""

    garment_seed: int
    init: str
    stages: list[DemoStage]


@dataclass
class DemoSet:
    """Demonstrations of one task on one category.

    Attributes:
        task: registered task name, e.g. ``"fold.thirds"``.
        category: garment category.
        resolution: the demo garments' mesh resolution.
        demos: the demonstrations (1 to 5).
    """

    task: str
    category: str
    resolution: str
    demos: list[Demo]

    def save(self, path: str | os.PathLike) -> Path:
        """Writes the set to ``path`` (.npz), atomically."""
        meta = {
            "format_version": FORMAT_VERSION,
            "task": self.task,
            "category": self.category,
            "resolution": self.resolution,
            "demos": [
                {
                    "garment_seed": d.garment_seed,
                    "init": d.init,
                    "stages": [{"name": s.name, "points": list(s.point_names)} for s in d.stages],
                }
                for d in self.demos
            ],
        }
        arrays = {}
        for i, d in enumerate(self.demos):
            for k, s in enumerate(d.stages):
                for field in ("points", "vertex_ids", "indices", "errors"):
                    arrays[f"d{i}_s{k}_{field}"] = getattr(s, field)
        return write_npz(path, meta=np.array(json.dumps(meta)), **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> DemoSet:
        """Reads a set written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"demo file {str(path)!r} does not exist (ugm-demo writes it)")
        with np.load(path, allow_pickle=False) as data:
            if "meta" not in data.files:
                raise ValueError(f"{str(path)!r} is not a demo file: no 'meta'")
            meta = json.loads(str(data["meta"]))
            if meta.get("format_version") != FORMAT_VERSION:
                raise ValueError(
                    f"{str(path)!r} has demo format {meta.get('format_version')!r}, this ugm "
                    f"reads {FORMAT_VERSION}"
                )
            demos = []
            for i, d in enumerate(meta["demos"]):
                stages = []
                for k, s in enumerate(d["stages"]):
                    arrays = {f: data[f"d{i}_s{k}_{f}"] for f in ("points", "vertex_ids")}
                    arrays |= {f: data[f"d{i}_s{k}_{f}"] for f in ("indices", "errors")}
                    stages.append(DemoStage(s["name"], tuple(s["points"]), **arrays))
                demos.append(Demo(d["garment_seed"], d["init"], stages))
        return cls(meta["task"], meta["category"], meta["resolution"], demos)

    def check_for(self, task: Task, category: str) -> None:
        """Raises ValueError unless the set was recorded for ``task`` on ``category``."""
        if self.task != task.name or self.category != category:
            raise ValueError(
                f"the demonstrations are of task {self.task!r} on {self.category!r}, not "
                f"{task.name!r} on {category!r}"
            )
        names = [s.point_names for s in task.stages(category)]
        for d in self.demos:
            if [s.point_names for s in d.stages] != names:
                raise ValueError(
                    f"a demo of {self.task!r} has stages {[s.name for s in d.stages]} that do not "
                    "match the installed task's: record it again (ugm-demo)"
                )


def record_demos(
    task: Task,
    garments: list,
    *,
    inits: list[str],
    sim_config,
    seeds: list[int],
    observe_points: int,
    initial_options=None,
    cache_dir=None,
    resolution: str = "",
) -> DemoSet:
    """Records one demonstration per garment: from initial state ``inits[i]`` (seeded by
    ``seeds[i]``), each stage is observed, its points are found with the garment's
    ground-truth keypoints (the oracle) and, if another stage follows, the task acts on them.

    Args:
        task: the task.
        garments: demo garments (1 to 5), of one category.
        inits: initial-state kind of each demo.
        sim_config: the simulator's ``SimConfig``.
        seeds: seed of each demo's initial state.
        observe_points: points per observation.
        initial_options: ``InitialOptions`` for the initial states.
        cache_dir: initial-state cache directory (None: no cache).
        resolution: the garments' resolution, kept in the set's metadata.

    Raises:
        ValueError: no or more than 5 garments, mixed categories, or a demo that failed to run
            (e.g. the simulator diverged; the message says where).
    """
    from ugm.sim import GarmentSim
    from ugm.tasks.initial import make_initial_states

    if not 1 <= len(garments) <= MAX_SHOTS:
        raise ValueError(f"a demo set holds 1 to {MAX_SHOTS} demos, got {len(garments)} garments")
    if not len(inits) == len(seeds) == len(garments):
        raise ValueError("inits and seeds need one entry per garment")
    category = garments[0].category
    if any(g.category != category for g in garments):
        raise ValueError("demo garments must all be of one category")
    task.check_category(category)
    stages = task.stages(category)
    demos = []
    for garment, init, seed in zip(garments, inits, seeds, strict=True):
        sim = GarmentSim([garment], config=sim_config)
        episodes = Episodes(
            sim, category=category, seeds=[seed], observe_points=observe_points, cache_dir=None
        )
        make_initial_states(episodes, init, options=initial_options, cache_dir=cache_dir)
        recorded: list = []

        def keep(k, stage, w, obs, indices, scores, recorded=recorded, garment=garment):
            seen = garment.vertices[obs.vertex_ids[indices], :2]
            places = np.stack([flat_xy(ref, garment) for ref in stage.points.values()])
            recorded.append(
                DemoStage(
                    stage.name,
                    stage.point_names,
                    obs.points.astype(np.float32),
                    obs.vertex_ids.astype(np.int64),
                    indices.astype(np.int64),
                    np.linalg.norm(seen - places, axis=1).astype(np.float32),
                )
            )

        episodes.observers.append(keep)
        oracle = OraclePolicy()
        for k, stage in enumerate(stages):
            points, scores = episodes.choose(k, stage, oracle)
            if k + 1 < len(stages) and episodes.active[0]:
                episodes.check(task.act(episodes, k, points, scores), stage.name)
            if episodes.failures[0]:
                raise ValueError(
                    f"demo of {task.name} on {garment!r} from {init} failed: {episodes.failures[0]}"
                )
        demos.append(Demo(int(garment.seed), init, recorded))
    return DemoSet(task.name, category, str(resolution), demos)


def draw_demos(demos: DemoSet, out: str | os.PathLike) -> Path:
    """A picture of each demo's stages: the observation from above (grey) and the demonstrated
    points (coloured, named)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = len(demos.demos)
    cols = max(len(d.stages) for d in demos.demos)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 4 * rows), squeeze=False)
    for i, demo in enumerate(demos.demos):
        for k in range(cols):
            ax = axes[i, k]
            ax.set_axis_off()
            if k >= len(demo.stages):
                continue
            s = demo.stages[k]
            ax.scatter(s.points[:, 0], s.points[:, 1], s=1, c="0.75")
            chosen = s.points[s.indices]
            ax.scatter(chosen[:, 0], chosen[:, 1], s=30, c=np.arange(len(chosen)), cmap="tab10")
            for name, p in zip(s.point_names, chosen, strict=True):
                ax.annotate(name, p[:2], fontsize=7)
            ax.set_aspect("equal")
            ax.set_title(f"{demos.task} demo {i} ({demo.init}), {s.name}", fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
