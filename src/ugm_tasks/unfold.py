"""``unfold``: fling the garment flat with two arms (paper Section 5).

Four candidate grasp pairs per category; the pair whose two points the policy scores best
(mean score) is flung. At most ``max_flings`` flings, stopping early once the normalised
coverage exceeds ``stop_coverage``; success when the final normalised coverage exceeds
``success_coverage``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ugm.tasks import Episodes, Outcome, Primitive, Stage, Task

# (pair name, left point, right point) per category
PAIRS = {
    "tops": (
        ("shoulders", "left_shoulder", "right_shoulder"),
        ("sleeve_ends", "left_sleeve_end", "right_sleeve_end"),
        ("bottom_corners", "left_hem_corner", "right_hem_corner"),
        ("sleeve_middles", "left_sleeve_middle", "right_sleeve_middle"),
    ),
    "dress": (
        ("shoulders", "left_shoulder", "right_shoulder"),
        ("sleeve_ends", "left_sleeve_end", "right_sleeve_end"),
        ("bottom_corners", "left_hem_corner", "right_hem_corner"),
        ("waist_sides", "left_waist", "right_waist"),
    ),
    "trousers": (
        ("waist_corners", "left_waist_corner", "right_waist_corner"),
        ("outer_hems", "left_leg_outer_hem", "right_leg_outer_hem"),
        ("inner_hems", "left_leg_inner_hem", "right_leg_inner_hem"),
        ("hem_centres", "left_leg_hem_center", "right_leg_hem_center"),
    ),
}


@dataclass(frozen=True)
class Unfold(Task):
    """Fling to unfold.

    Attributes:
        max_flings: at most this many flings.
        stop_coverage: stop once the normalised coverage exceeds this.
        success_coverage: success when the final normalised coverage exceeds this.
    """

    max_flings: int = 3
    stop_coverage: float = 0.8
    success_coverage: float = 0.85

    summary_metrics: ClassVar[dict[str, str]] = {
        "mean_coverage": "coverage",
        "mean_initial_coverage": "initial_coverage",
        "mean_flings": "flings",
    }

    def stages(self, category: str) -> tuple[Stage, ...]:
        self.check_category(category)
        points = {}
        for _, left, right in PAIRS[category]:
            points[left], points[right] = left, right
        return (Stage("grasp_pairs", points),)

    @staticmethod
    def pair_scores(scores) -> np.ndarray:
        """(..., 2 * pairs) point scores -> (..., pairs) the mean score of each grasp pair."""
        scores = np.asarray(scores, dtype=np.float64)
        return scores.reshape(*scores.shape[:-1], -1, 2).mean(axis=-1)

    def act(self, episodes: Episodes, stage_index: int, points, scores):
        pairs = PAIRS[episodes.category]
        W = episodes.world_count
        best = self.pair_scores(scores).argmax(axis=1)  # (W,)
        pick = points.reshape(W, len(pairs), 2, 3)[np.arange(W), best]  # (W, 2, 3)
        for w in np.flatnonzero(episodes.active):
            episodes.info[w].setdefault("pairs", []).append(pairs[best[w]][0])
        return episodes.sim.fling(pick, active=episodes.active.copy())

    def primitive(
        self, category: str, stage_index: int, points, scores, *, sim_config=None
    ) -> Primitive:
        """``fling`` by the best-scored grasp pair (``pick0``, ``pick1``: its left and right
        point); ``params``: the pair, every pair's mean score and the swing speed."""
        self.check_category(category)
        pairs = PAIRS[category]
        means = self.pair_scores(scores)
        best = int(means.argmax())
        pick = np.asarray(points, dtype=np.float64).reshape(len(pairs), 2, 3)[best]
        params = {
            "pair": pairs[best][0],
            "pair_scores": {name: float(m) for (name, _, _), m in zip(pairs, means, strict=True)},
        }
        if sim_config is not None:
            params["speed"] = sim_config.gripper.fling_speed
        return Primitive("fling", {"pick0": pick[0], "pick1": pick[1]}, params)

    def rollout(self, episodes: Episodes, policy) -> None:
        (stage,) = self.stages(episodes.category)
        coverage = self._coverage(episodes)
        for w in range(episodes.world_count):
            episodes.info[w].update(initial_coverage=coverage[w], flings=0, coverages=[])
        for _ in range(self.max_flings):
            for w in np.flatnonzero(episodes.active & (coverage > self.stop_coverage)):
                episodes.active[w] = False  # unfolded enough: this episode stops
            if not episodes.active.any():
                return
            points, scores = episodes.choose(0, stage, policy)
            if not episodes.active.any():
                return
            acting = episodes.active.copy()
            episodes.check(self.act(episodes, 0, points, scores), "fling")
            coverage = self._coverage(episodes)
            for w in np.flatnonzero(acting):
                episodes.info[w]["flings"] += 1
                episodes.info[w]["coverages"].append(coverage[w])

    def judge(self, episodes: Episodes) -> list[Outcome]:
        out = []
        for w, c in enumerate(self._coverage(episodes)):
            info = episodes.info[w]
            good = c > self.success_coverage
            out.append(
                Outcome(
                    bool(good),
                    {
                        "coverage": c,
                        "initial_coverage": info.get("initial_coverage", float("nan")),
                        "flings": float(info.get("flings", 0)),
                    },
                    f"final normalised coverage {c:.3f} "
                    f"({'>' if good else '<='} {self.success_coverage}) "
                    f"after {info.get('flings', 0)} fling(s)",
                )
            )
        return out

    def success_rule(self) -> str:
        return (
            f"success: final normalised coverage > {self.success_coverage} (SoftGym coverage "
            f"over the flat garment's; at most {self.max_flings} flings, stopping early above "
            f"{self.stop_coverage}; final state, not the best one)"
        )

    @staticmethod
    def _coverage(episodes: Episodes) -> np.ndarray:
        from ugm.sim import metrics

        q = episodes.sim.positions()
        return np.array([metrics.coverage(q[w], g) for w, g in enumerate(episodes.garments)])


UNFOLD = Unfold(
    name="unfold",
    categories=("tops", "dress", "trousers"),
    init_kinds=("RAND", "DROP"),
    description="fling with two arms until flat (best of 4 grasp pairs, at most 3 flings)",
)
