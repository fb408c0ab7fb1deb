"""Functional pairs for few-shot adaptation: two demonstrations of one task stage, and their
demonstrated points, point for point.

A task stage names the points a policy chooses (e.g. ``pick0``, ``place0``); each demonstration
of the stage has an observed cloud and the index of each of those points in it. Functional
point i of demo a is the positive of functional point i of demo b, whatever garment and state
either shows. Negatives are uniform over the other cloud, except the points within
``exclusion_radius`` of the positive (in the observed cloud): a neighbour of the demonstrated
point is as good a choice, and must not be pushed away.

Each item has the keys of a self-play training pair (``ugm.data.pairs.make_pair``) that the
learner and the FA loss read: ``points_a``, ``points_b`` (N, 3), ``positive_a``,
``positive_b``, ``positive_valid`` (P,), ``negative_b`` (P, M), ``kind`` (``FUNCTIONAL``) and
``same_garment``.
"""

from __future__ import annotations

import numpy as np
import torch

FUNCTIONAL = 2  # the pair kind, beside ugm.data.pairs.DEFORM (0) and OBJECT (1)

__all__ = ["FUNCTIONAL", "FunctionalPairs"]


class FunctionalPairs(torch.utils.data.Dataset):
    """Random pairs of demonstrations of one stage; item ``i`` is always the same pair.

    Args:
        clouds: ``clouds[d][k]`` is demo d's stage k: its observed points (N, 3) float32, m,
            and the index (P_k,) int64 of each of the stage's points in them, -1 for a point
            left out of the adaptation (e.g. hidden when demonstrated).
        negatives: negatives per functional point.
        exclusion_radius: no negative lies this close to its positive, m.
        points: points per cloud in an item, drawn without replacement and always keeping the
            demonstrated points; None for the smallest recorded cloud's size.
        length: items.
        seed: item ``i`` draws from ``default_rng([seed, i])``.

    Raises:
        ValueError: fewer than two demos, demos of different stages, indices out of range,
            or a stage with no point that two demos share.
    """

    def __init__(
        self,
        clouds: list[list[tuple[np.ndarray, np.ndarray]]],
        *,
        negatives: int = 150,
        exclusion_radius: float = 0.03,
        points: int | None = None,
        length: int = 1000,
        seed: int = 0,
    ) -> None:
        if len(clouds) < 2:
            raise ValueError(
                f"functional pairs need at least two demonstrations, got {len(clouds)}"
            )
        sizes = {tuple(len(i) for _, i in demo) for demo in clouds}
        if len(sizes) != 1:
            raise ValueError(
                f"the demonstrations have different stages (points per stage: {sizes})"
            )
        for d, demo in enumerate(clouds):
            for k, (p, i) in enumerate(demo):
                if p.ndim != 2 or p.shape[1] != 3 or i.max(initial=-1) >= len(p) or i.min() < -1:
                    raise ValueError(f"demo {d} stage {k}: points {p.shape}, indices {i.tolist()}")
        self.stages = [k for k in range(len(clouds[0])) if self._shared(clouds, k) >= 2]
        if not self.stages:
            raise ValueError("no stage has a point kept in two demonstrations: nothing to adapt")
        if negatives < 1 or not exclusion_radius >= 0:
            raise ValueError(f"need negatives >= 1 and exclusion_radius >= 0, got {negatives}, "
                             f"{exclusion_radius}")  # fmt: skip
        smallest = min(len(p) for demo in clouds for p, _ in demo)
        most = max(sizes.pop())  # the most points a stage names
        self.points = smallest if points is None else int(points)
        if not most <= self.points <= smallest:
            raise ValueError(f"points={self.points}: need {most} (a stage's points) to "
                             f"{smallest} (the smallest demo cloud)")  # fmt: skip
        self.clouds, self.negatives, self.radius = clouds, negatives, exclusion_radius
        self.positives = max(len(i) for _, i in clouds[0])
        self.length, self.seed = length, seed

    @staticmethod
    def _shared(clouds, k: int) -> int:
        """How many demos keep at least one point of stage k."""
        return sum(bool((demo[k][1] >= 0).any()) for demo in clouds)

    def __len__(self) -> int:
        return self.length

    def _subsample(self, k: int, d: int, rng) -> tuple[np.ndarray, np.ndarray]:
        """Demo d's stage-k cloud cut to ``self.points`` points (the demonstrated ones kept)
        and the new index of each demonstrated point (-1 stays -1)."""
        points, index = self.clouds[d][k]
        kept = np.unique(index[index >= 0])
        others = np.setdiff1d(np.arange(len(points)), kept)
        chosen = np.concatenate([kept, rng.choice(others, self.points - len(kept), replace=False)])
        chosen = rng.permutation(chosen)
        where = np.full(len(points), -1, dtype=np.int64)
        where[chosen] = np.arange(len(chosen))
        return points[chosen].astype(np.float32), np.where(index >= 0, where[index], -1)

    def __getitem__(self, i: int) -> dict:
        rng = np.random.default_rng([self.seed, i])
        k = int(rng.choice(self.stages))
        keeping = [d for d in range(len(self.clouds)) if (self.clouds[d][k][1] >= 0).any()]
        while True:  # two demos sharing a point of stage k (some pair does: see __init__)
            a, b = rng.choice(keeping, size=2, replace=False)
            if ((self.clouds[a][k][1] >= 0) & (self.clouds[b][k][1] >= 0)).any():
                break
        points_a, index_a = self._subsample(k, a, rng)
        points_b, index_b = self._subsample(k, b, rng)
        P, M = self.positives, self.negatives
        valid = np.zeros(P, dtype=bool)
        valid[: len(index_a)] = (index_a >= 0) & (index_b >= 0)
        positive_a = np.zeros(P, dtype=np.int64)
        positive_b = np.zeros(P, dtype=np.int64)
        positive_a[valid] = index_a[valid[: len(index_a)]]
        positive_b[valid] = index_b[valid[: len(index_b)]]
        negative_b = np.zeros((P, M), dtype=np.int64)
        for p in np.flatnonzero(valid):
            far = np.linalg.norm(points_b - points_b[positive_b[p]], axis=1) > self.radius
            candidates = np.flatnonzero(far)
            if not len(candidates):
                valid[p] = False  # the whole cloud lies within the radius: no negative
                continue
            negative_b[p] = rng.choice(candidates, size=M)
        return {
            "points_a": points_a,  # (N, 3)
            "points_b": points_b,  # (N, 3)
            "positive_a": positive_a,  # (P,)
            "positive_b": positive_b,  # (P,)
            "positive_valid": valid,  # (P,)
            "negative_b": negative_b,  # (P, M)
            "kind": np.int64(FUNCTIONAL),
            "same_garment": np.bool_(False),
            "from_flat": np.bool_(False),
        }
