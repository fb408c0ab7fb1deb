"""``unfold``: fling the garment flat with two arms (paper Section 5).

Four candidate grasp pairs per category; the pair whose two points the policy scores best
(mean score) is flung; of those tied, the first of ``prefer`` (by default the bottom corners,
then the sleeve middles, then the waist corners: the pairs whose flings spread tops, the dress
and the trousers, measured in docs/benchmarks.md), else the widest. At most ``max_flings``
flings, stopping early once the normalised coverage exceeds ``stop_coverage``; success when the
final normalised coverage exceeds ``success_coverage``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ugm.tasks import Episodes, Outcome, Primitive, Stage, Task, flat_xy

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
        tie_tolerance: pairs whose mean scores are this close to the best count as tied.
        prefer: pair names (``PAIRS``) flung first among tied pairs, in this order; tied pairs
            not named go by width (the widest first). Names of another category's pairs are
            skipped (trousers have no bottom corners). Empty: the widest of the tie.
    """

    max_flings: int = 3
    stop_coverage: float = 0.8
    success_coverage: float = 0.85
    tie_tolerance: float = 1e-6
    prefer: tuple[str, ...] = ("bottom_corners", "sleeve_middles", "waist_corners")

    summary_metrics: ClassVar[dict[str, str]] = {
        "mean_coverage": "coverage",
        "mean_initial_coverage": "initial_coverage",
        "mean_flings": "flings",
        "mean_rest_speed": "rest_speed",
    }

    def __post_init__(self):
        super().__post_init__()
        # one name from the command line (task.params.prefer=bottom_corners) or a list
        prefer = (self.prefer,) if isinstance(self.prefer, str) else tuple(self.prefer)
        object.__setattr__(self, "prefer", prefer)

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
        best = self.choose_pairs(episodes, scores)  # (W,)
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

    def choose_pairs(self, episodes: Episodes, scores) -> np.ndarray:
        """(W,) index into the category's pairs of the pair each world flings: the best mean
        score; among pairs within ``tie_tolerance`` of it, the first of ``prefer`` tied, else
        the widest (the pair whose keypoints lie farthest apart on the flat garment). A learned
        policy's scores rarely tie; the oracle's do (every point found within an edge scores
        0), and then this is its choice."""
        pairs = PAIRS[episodes.category]
        names = [name for name, _, _ in pairs]
        known = {name for category_pairs in PAIRS.values() for name, _, _ in category_pairs}
        unknown = [name for name in self.prefer if name not in known]
        if unknown:
            raise ValueError(
                f"unfold prefer: {unknown} are not grasp pairs of any category; "
                f"{episodes.category}'s are {names}"
            )
        # rank of each pair: the preferred ones first, in their order
        rank = np.array([-self.prefer.index(n) if n in self.prefer else -np.inf for n in names])
        W = episodes.world_count
        mean = self.pair_scores(np.asarray(scores).reshape(W, 2 * len(pairs)))  # (W, pairs)
        out = np.zeros(W, dtype=np.int64)
        for w, g in enumerate(episodes.garments):
            width = np.array([np.linalg.norm(flat_xy(a, g) - flat_xy(b, g)) for _, a, b in pairs])
            tied = mean[w] >= mean[w].max() - self.tie_tolerance
            order = np.lexsort((width, rank))  # ascending by rank, then width: the last wins
            out[w] = int(order[tied[order]][-1])
        return out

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
        speeds = episodes.rest_speeds()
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
                        "rest_speed": speeds[w],  # the fastest particle's speed, m/s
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
            f"{self.stop_coverage}; final state, not the best one; {self.judged_when()})"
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
