"""``Actor``: a task's points chosen in a depth camera's point cloud by the ``ours`` policy (a
trained descriptor and a demonstration), returned in the cloud's own frame and units.

The cloud goes into the table frame (metres, z up, the table at z = 0: the frame of the
simulator and the demonstrations), the garment is segmented and sampled as the simulator's
camera samples it, and each stage's points are chosen by the very code ``ugm-evaluate`` runs
(:meth:`ugm.tasks.OursPolicy.choose`).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ugm.act._src.cloud import check_points, metres_per_unit, read_cloud
from ugm.act._src.segment import GarmentOptions, segment_garment
from ugm.act._src.table import (
    PlaneOptions,
    TableFrame,
    extrinsics_frame,
    find_table,
    read_extrinsics,
)
from ugm.tasks.task import Primitive

__all__ = ["Actions", "Actor", "StageActions"]

log = logging.getLogger("ugm.act")

FORMAT_VERSION = 1
DRAWN_TABLE_POINTS = 4000


@dataclass
class StageActions:
    """One stage's choice.

    Attributes:
        name: the task's stage name, e.g. ``"step1"``.
        point_names: the stage's point names, in order.
        rows: (P,) int64 the chosen points' rows in the input cloud (NaN rows counted).
        points: (P, 3) float64 the chosen points, input frame and units.
        points_table: (P, 3) float64 the same, table frame, m.
        scores: (P,) float32 cosine similarity to the demonstration's features.
        primitive: what the task runs on them, points in the table frame.
        primitive_points: the primitive's points, input frame and units.
    """

    name: str
    point_names: tuple[str, ...]
    rows: np.ndarray
    points: np.ndarray
    points_table: np.ndarray
    scores: np.ndarray
    primitive: Primitive
    primitive_points: dict[str, np.ndarray]


@dataclass
class Actions:
    """What :meth:`Actor.act` found in one cloud.

    Attributes:
        task: registered task name, e.g. ``"fold.thirds"``.
        category: garment category.
        cloud: names the cloud (its path, or ``"<array>"``).
        units: the cloud's units, ``"m"`` or ``"mm"``.
        frame: input -> table frame.
        points_in: rows of the input cloud; ``finite``: how many of them are finite.
        garment_rows: (G,) int64 the garment's rows in the input cloud.
        sample_rows: (N,) int64 the rows the network saw (sampled from the garment).
        sample_table: (N, 3) float32 those points in the table frame, m.
        table_xy: (T, 2) float32 some table points, table frame, m (for the picture).
        stages: one per stage chosen.
    """

    task: str
    category: str
    cloud: str
    units: str
    frame: TableFrame
    points_in: int
    finite: int
    garment_rows: np.ndarray
    sample_rows: np.ndarray
    sample_table: np.ndarray
    table_xy: np.ndarray
    stages: list[StageActions] = field(default_factory=list)

    def to_json(self) -> dict:
        """The actions as JSON values (what ``actions.json`` holds)."""
        normal, offset = self.frame.plane_in_input()
        g = self.sample_table
        return {
            "format_version": FORMAT_VERSION,
            "task": self.task,
            "category": self.category,
            "cloud": self.cloud,
            "units": self.units,
            "frame": {
                "source": self.frame.source,
                "input_to_table": self.frame.matrix().tolist(),
                "table_normal": normal.tolist(),
                "table_offset": offset,
                "note": "table = input_to_table @ [p, 1] (metres, z up, the table at z = 0); "
                "the table plane in the input frame: table_normal @ p + table_offset = 0",
            },
            "cloud_points": self.points_in,
            "finite_points": self.finite,
            "garment": {
                "points": len(self.garment_rows),
                "sampled": len(self.sample_rows),
                "extent_m": (g.max(axis=0) - g.min(axis=0)).round(4).tolist(),
                "height_m": float(g[:, 2].max()),
            },
            "stages": [_stage_json(s) for s in self.stages],
        }


def _stage_json(s: StageActions) -> dict:
    points = {
        name: {
            "row": int(s.rows[i]),
            "input": s.points[i].tolist(),
            "table": s.points_table[i].round(6).tolist(),
            "score": float(s.scores[i]),
        }
        for i, name in enumerate(s.point_names)
    }
    primitive = {
        "name": s.primitive.name,
        "points": {
            name: {"input": s.primitive_points[name].tolist(), "table": p.round(6).tolist()}
            for name, p in s.primitive.points.items()
        },
        "params": s.primitive.params,
    }
    return {"name": s.name, "points": points, "primitive": primitive}


class Actor:
    """Chooses a task's points in point clouds with a trained descriptor and demonstrations.

    Args:
        policy: the ``ours`` policy (:class:`ugm.tasks.OursPolicy`): checkpoint and demos.
        task: the task the demos are of (:class:`ugm.tasks.Task`).
        category: the garment category.
        sim_config: the simulator settings the primitives' parameters come from (optional).
        points: points sampled from the garment for the network (``ugm-evaluate``'s
            ``observe_points``).
        seed: seeds that sampling and the plane search.
        plane: how the table plane is found without extrinsics.
        garment: how the garment is segmented and checked.

    Raises:
        ValueError: the checkpoint's category is not the demos'.
    """

    def __init__(
        self,
        policy,
        task,
        *,
        category: str,
        sim_config=None,
        points: int = 10_000,
        seed: int = 0,
        plane: PlaneOptions | None = None,
        garment: GarmentOptions | None = None,
    ) -> None:
        trained = policy.descriptor.category
        if trained not in (category, "?"):
            raise ValueError(
                f"the checkpoint was trained on {trained!r}, the demonstrations are of "
                f"{category!r}: use a {category} checkpoint (or category={trained})"
            )
        if points < 1:
            raise ValueError(f"points must be >= 1, got {points}")
        self.policy = policy
        self.task = task
        self.category = category
        self.sim_config = sim_config
        self.points = int(points)
        self.seed = int(seed)
        self.plane = plane or PlaneOptions(seed=seed)
        self.garment = garment or GarmentOptions()

    @classmethod
    def load(
        cls, ckpt: str | os.PathLike, demo: str | os.PathLike, *, device: str = "cpu", **options
    ) -> Actor:
        """An actor from a ``ugm-train`` checkpoint and a ``ugm-demo`` file; the task and
        category are the demonstrations'. ``options``: those of :class:`Actor`."""
        from ugm.tasks import DemoSet, load_task, make_policy

        demos = DemoSet.load(demo)
        task = load_task(demos.task)
        demos.check_for(task, demos.category)
        policy = make_policy("ours", ckpt=ckpt, demos=demos, device=device)
        return cls(policy, task, category=demos.category, **options)

    def stages(self):
        """The task's stages on this category."""
        return self.task.stages(self.category)

    def act(
        self,
        cloud,
        *,
        camera: str | os.PathLike | TableFrame | None = None,
        units: str = "auto",
        stage: str | None = None,
    ) -> Actions:
        """Chooses the task's points in ``cloud``.

        Args:
            cloud: a point-cloud file (.ply, .pcd, .npz, .npy) or an (N, 3) / (H, W, 3) array,
                in any camera frame, metres or millimetres; NaN points (an organised cloud's
                holes) are skipped.
            camera: the camera's extrinsics: a JSON file (see ``read_extrinsics``), a (4, 4)
                camera-to-world matrix (z up, m, the table at z = 0), or a
                :class:`TableFrame`; None: the table plane is found in the cloud, seen from the
                cloud's origin.
            units: ``"m"``, ``"mm"`` or ``"auto"``.
            stage: one stage by name; None: every stage, each chosen on this cloud.

        Raises:
            CloudError: a cloud that cannot be acted on (empty, all NaN, no table plane, no
                garment, a garment too small or cut off); the message says which.
            ValueError: an unknown stage.
        """
        stages = self._stages(stage)
        source = str(cloud) if isinstance(cloud, str | os.PathLike) else "<array>"
        raw = read_cloud(cloud) if isinstance(cloud, str | os.PathLike) else cloud
        raw, finite = check_points(raw, source)
        scale, unit = metres_per_unit(raw[finite], units, source)
        if isinstance(camera, TableFrame):  # it holds its own unit
            frame, unit = camera, "m" if camera.scale == 1.0 else "mm"
        elif isinstance(camera, str | os.PathLike):
            frame = read_extrinsics(camera, scale)
        elif camera is not None:
            frame = extrinsics_frame(camera, scale)
        else:
            frame = find_table(raw[finite], scale, self.plane, source)
        table = frame.to_table(raw[finite])  # (M, 3) m
        garment = segment_garment(table, self.garment, source)  # into finite
        rng = np.random.default_rng(self.seed)
        pick = np.sort(rng.choice(len(garment), self.points, replace=len(garment) < self.points))
        sample = garment[pick]  # into finite
        sample_table = table[sample].astype(np.float32)
        log.info(
            "%s: %d points (%d finite, %s), table from %s, garment %d points, %d sampled",
            source, len(raw), len(finite), unit, frame.source, len(garment), len(sample),
        )  # fmt: skip
        lower = np.flatnonzero(table[:, 2] <= self.garment.min_height)
        drawn = lower[rng.choice(len(lower), min(len(lower), DRAWN_TABLE_POINTS), replace=False)]
        actions = Actions(
            task=self.task.name,
            category=self.category,
            cloud=source,
            units=unit,
            frame=frame,
            points_in=len(raw),
            finite=len(finite),
            garment_rows=finite[garment],
            sample_rows=finite[sample],
            sample_table=sample_table,
            table_xy=table[drawn, :2].astype(np.float32),
        )
        for k, s in stages:
            indices, scores = self.policy.choose(k, s, sample_table)
            rows = finite[sample[indices]]
            chosen = table[sample[indices]]
            primitive = self.task.primitive(
                self.category, k, chosen, scores, sim_config=self.sim_config
            )
            named = np.stack(list(primitive.points.values())) if primitive.points else chosen[:0]
            back = dict(zip(primitive.points, frame.to_input(named), strict=True))
            actions.stages.append(
                StageActions(
                    s.name, s.point_names, rows, raw[rows], chosen, scores, primitive, back
                )
            )
        return actions

    def _stages(self, stage: str | None):
        stages = list(enumerate(self.stages()))
        if stage is None:
            return stages
        chosen = [(k, s) for k, s in stages if s.name == stage]
        if not chosen:
            raise ValueError(
                f"task {self.task.name!r} has no stage {stage!r}: valid are "
                f"{[s.name for _, s in stages]}"
            )
        return chosen

    def save(self, actions: Actions, out_dir: str | os.PathLike) -> tuple[Path, Path]:
        """Writes ``actions.json`` and ``actions.png`` (the cloud coloured by correspondence
        with the demonstration, the chosen points marked) into ``out_dir``, atomically."""
        from ugm._atomic import write_json
        from ugm.act._src.draw import draw_actions

        out_dir = Path(out_dir)
        path = write_json(out_dir / "actions.json", actions.to_json())
        picture = draw_actions(actions, self.policy, out_dir / "actions.png")
        return path, picture
