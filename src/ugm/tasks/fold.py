"""Fold strategies: a fold is a named sequence of steps, each a one- or two-arm pick-and-place
of demonstrated points. A new strategy is a :class:`FoldStrategy` value registered under
``fold.<name>`` in the entry-point group ``ugm.tasks``; nothing else to write.

Success: every pair of points the fold brings together (each step's pick point and place point,
measured on the final state) lies within ``keypoint_bar`` metres, and the footprint IoU with the
target fold (the same strategy done with ground-truth keypoints on the same garment laid flat,
best in-plane rotation) is at least ``iou_bar``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from ugm.tasks._io import read_state, write_npz
from ugm.tasks.task import Episodes, Outcome, Primitive, Ref, Stage, Task, flat_vertex

__all__ = ["FoldStep", "FoldStrategy"]


@dataclass(frozen=True)
class FoldStep:
    """One step: arm ``a`` picks ``pick[a]`` and places it on ``place[a]`` (1 or 2 arms).

    Attributes:
        pick, place: ground-truth places (keypoint names or ``Between``), one per arm.
    """

    pick: tuple[Ref, ...]
    place: tuple[Ref, ...]

    def __post_init__(self) -> None:
        if len(self.pick) != len(self.place) or len(self.pick) not in (1, 2):
            raise ValueError(
                f"a fold step needs 1 or 2 arms with one place each, got pick={self.pick!r} "
                f"place={self.place!r}"
            )


@dataclass(frozen=True)
class FoldStrategy(Task):
    """A fold as a sequence of pick-and-place steps.

    Attributes:
        steps: the steps, in order.
        keypoint_bar: each pair the fold brings together must end within this distance, m.
        iou_bar: footprint IoU with the target fold must reach this.
    """

    init_kinds: tuple[str, ...] = ("FLAT", "FLING")
    steps: tuple[FoldStep, ...] = ()
    keypoint_bar: float = 0.1
    iou_bar: float = 0.7

    summary_metrics: ClassVar[dict[str, str]] = {
        "mean_iou": "iou",
        "mean_keypoint_distance": "keypoint_distance",
        "mean_rest_speed": "rest_speed",
    }
    _FIXED: ClassVar[tuple[str, ...]] = (*Task._FIXED, "steps")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.steps:
            raise ValueError(f"fold strategy {self.name!r} has no steps")

    @property
    def arms(self) -> int:
        """The most arms any step uses."""
        return max(len(s.pick) for s in self.steps)

    def stages(self, category: str) -> tuple[Stage, ...]:
        self.check_category(category)
        out = []
        for k, step in enumerate(self.steps):
            points = {f"pick{a}": ref for a, ref in enumerate(step.pick)}
            points |= {f"place{a}": ref for a, ref in enumerate(step.place)}
            out.append(Stage(f"step{k + 1}", points))
        return tuple(out)

    def act(self, episodes: Episodes, stage_index: int, points, scores):
        arms = len(self.steps[stage_index].pick)
        return episodes.sim.pick_place(
            points[:, :arms], points[:, arms:], active=episodes.active.copy()
        )

    def primitive(
        self, category: str, stage_index: int, points, scores, *, sim_config=None
    ) -> Primitive:
        """``pick_place``: arm ``a`` picks ``pick{a}`` and places it on ``place{a}``, lifting
        ``lift_height`` above the higher of the two, at ``speed``."""
        self.check_category(category)
        arms = len(self.steps[stage_index].pick)
        p = np.asarray(points, dtype=np.float64)
        named = {f"pick{a}": p[a] for a in range(arms)}
        named |= {f"place{a}": p[arms + a] for a in range(arms)}
        params: dict = {"arms": arms}
        if sim_config is not None:
            params |= {"lift_height": sim_config.gripper.lift_height}
            params |= {"speed": sim_config.gripper.speed}
        return Primitive("pick_place", named, params)

    def pairs(self) -> list[tuple[Ref, Ref]]:
        """The (pick, place) pairs of every step: what a good fold brings together."""
        return [pair for s in self.steps for pair in zip(s.pick, s.place, strict=True)]

    def success_rule(self) -> str:
        return (
            f"success: every point pair the fold brings together (each step's pick and place) "
            f"within {self.keypoint_bar} m, and footprint IoU >= {self.iou_bar} with the target "
            "fold (this strategy with ground-truth keypoints on the same garment laid flat; "
            f"best in-plane rotation or mirror); {self.judged_when()}"
        )

    def judge(self, episodes: Episodes) -> list[Outcome]:
        from ugm.sim import metrics

        ran = [w for w in range(episodes.world_count) if not episodes.failures[w]]
        targets = dict(zip(ran, self.targets(episodes, ran), strict=True))
        final = episodes.sim.positions()
        speeds = episodes.rest_speeds()
        out = []
        for w, g in enumerate(episodes.garments):
            if w not in targets:
                out.append(Outcome(False, error=episodes.failures[w]))
                continue
            target, error = targets[w]
            if error:
                out.append(Outcome(False, error=f"target fold: {error}"))
                continue
            q = final[w]
            dists = [
                float(np.linalg.norm(q[flat_vertex(a, g)] - q[flat_vertex(b, g)]))
                for a, b in self.pairs()
            ]
            iou = metrics.footprint_iou(q, target, g.faces)
            close = max(dists) <= self.keypoint_bar
            good = iou >= self.iou_bar
            reason = (
                f"IoU {iou:.3f} ({'>=' if good else '<'} {self.iou_bar}), largest pair distance "
                f"{max(dists):.3f} m ({'<=' if close else '>'} {self.keypoint_bar} m)"
            )
            metrics_w = {
                "iou": float(iou),
                "keypoint_distance": float(np.mean(dists)),
                "max_keypoint_distance": float(max(dists)),
                "rest_speed": speeds[w],  # the fastest particle's speed when judged, m/s
            }
            out.append(Outcome(bool(close and good), metrics_w, reason))
        return out

    def targets(self, episodes: Episodes, worlds: list[int]) -> list[tuple[np.ndarray | None, str]]:
        """For each of ``worlds``, the target fold's final positions ((V, 3) m) and why it
        failed ("" when it did not): this strategy with the oracle on the world's garment laid
        flat, made in one extra simulator batch and cached under ``episodes.cache_dir``."""
        from ugm.sim import GarmentSim
        from ugm.tasks.initial import garment_key, sim_key
        from ugm.tasks.policies import OraclePolicy

        config = episodes.sim.config
        spec = [repr(self.steps), sim_key(config), episodes.observe_points]
        if self.rest_time:  # judged later than the settling: a target of its own
            spec.append(self.rest_time)
        spec = json.dumps(spec, sort_keys=True)
        chosen = [episodes.garments[w] for w in worlds]
        digest = hashlib.sha1(spec.encode()).hexdigest()[:10]
        keys = [f"{garment_key(g)}-{digest}" for g in chosen]
        root = None if episodes.cache_dir is None else Path(episodes.cache_dir) / "fold_targets"
        found: dict[str, tuple[np.ndarray, str]] = {}
        for key in keys:
            state = None if root is None else read_state(root / self.name / f"{key}.npz")
            if state is not None:
                found[key] = state
        todo = {k: g for k, g in zip(keys, chosen, strict=True) if k not in found}
        if todo:
            sim = GarmentSim(list(todo.values()), config=config)
            flat = Episodes(
                sim,
                category=episodes.category,
                seeds=[0] * len(todo),
                observe_points=episodes.observe_points,
            )
            self.rollout(flat, OraclePolicy())
            self.rest(flat)
            for w, (key, q) in enumerate(zip(todo, sim.positions(), strict=True)):
                found[key] = (q, flat.failures[w])
                if root is not None:
                    path = root / self.name / f"{key}.npz"
                    write_npz(path, positions=q, failure=np.array(flat.failures[w]))
        return [(None, found[k][1]) if found[k][1] else found[k] for k in keys]
