"""The training phases as Lightning callbacks; each adds its loss term while it is active.

    CrossDeformation   CD, eq. 1: one garment in two states
    CrossObject        CO, eq. 2: skeleton points of two garments
    CoarseToFine       C2F, eq. 3: the model's own mistakes, mined online, weighted by distance
    FewShotAdaptation  FA: a task's demonstrated points pulled together, after training

A phase is active from ``start`` to ``stop``, fractions of the run's ``max_steps``. Leaving a
phase out of ``conf/phase`` is that ablation: its loss term and, for CD and CO, its pairs go.
FA is not a training phase: ``ugm-adapt`` runs it on a trained checkpoint (its ablation is the
checkpoint before and after).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import lightning as L
import numpy as np
import torch

from ugm.data.functional import FUNCTIONAL, FunctionalPairs
from ugm.data.pairs import DEFORM, OBJECT
from ugm.learn.losses import info_nce, weighted_info_nce

if TYPE_CHECKING:
    from ugm.tasks.demos import DemoSet


def gather_points(features: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """features (B, N, D), index (B, ...) -> (B, ..., D)."""
    B, D = features.shape[0], features.shape[-1]
    flat = index.reshape(B, -1)  # (B, K)
    picked = torch.gather(features, 1, flat[..., None].expand(-1, -1, D))  # (B, K, D)
    return picked.reshape(*index.shape, D)


class Phase(L.Callback):
    """A loss term with a weight and a schedule.

    Args:
        weight: multiplies the term in the total loss.
        start, stop: the active part of the run, fractions of ``trainer.max_steps``.
    """

    name = "phase"
    pair_kind: str | None = None  # the training pairs this phase needs

    def __init__(self, *, weight: float = 1.0, start: float = 0.0, stop: float = 1.0) -> None:
        if not 0.0 <= start < stop <= 1.0:
            raise ValueError(f"{self.name}: need 0 <= start < stop <= 1, got {start}, {stop}")
        if weight < 0:
            raise ValueError(f"{self.name}: weight must be >= 0, got {weight}")
        self.weight, self.start, self.stop = weight, start, stop

    def setup(self, trainer, pl_module, stage: str) -> None:
        datamodule = getattr(trainer, "datamodule", None)
        if self.pair_kind is not None and datamodule is not None:
            datamodule.pair_kinds.add(self.pair_kind)

    def active(self, step: int, max_steps: int) -> bool:
        return self.start * max_steps <= step < self.stop * max_steps

    def loss(self, learner, batch: dict, features_a, features_b) -> torch.Tensor | None:
        """This phase's term on the batch, or None when the batch holds nothing for it."""
        raise NotImplementedError


class _PairPhase(Phase):
    """InfoNCE over the batch's pairs of one kind (CD and CO share it)."""

    kind: int

    def loss(self, learner, batch, features_a, features_b):
        rows = (batch["kind"] == self.kind)[:, None] & batch["positive_valid"]  # (B, P)
        if not rows.any():
            return None
        query = gather_points(features_a, batch["positive_a"])[rows]  # (Q, D)
        positive = gather_points(features_b, batch["positive_b"])[rows]  # (Q, D)
        negative = gather_points(features_b, batch["negative_b"])[rows]  # (Q, M, D)
        return info_nce(query, positive, negative, temperature=learner.temperature)


class CrossDeformation(_PairPhase):
    """CD (eq. 1): a point and the same place of the garment in another state attract."""

    name, pair_kind, kind = "cd", "deform", DEFORM


class CrossObject(_PairPhase):
    """CO (eq. 2): skeleton point i of two garments of the category attract."""

    name, pair_kind, kind = "co", "object", OBJECT


class CoarseToFine(Phase):
    """C2F (eq. 3): online hard negatives from the model's own mistakes on same-garment pairs.

    For each query with a true match, the wrong points are those of the other cloud scoring
    above ``alpha`` (cosine) yet lying farther than ``beta`` from the true match on the flat
    garment; the ``hard_negatives`` best-scoring of them are the negatives, each weighted by its
    flat distance in units of ``beta`` (so farther mistakes cost more). The offline CD and CO
    terms go on beside it. Logs the share of queries whose best match is such a mistake.

    Args:
        alpha: score above which a wrong point counts, cosine similarity.
        beta: flat-garment distance beyond which a point is wrong, m.
        hard_negatives: negatives kept per query.
    """

    name, pair_kind = "c2f", "deform"

    def __init__(
        self,
        *,
        alpha: float = 0.5,
        beta: float = 0.05,
        hard_negatives: int = 150,
        weight: float = 1.0,
        start: float = 0.8,
        stop: float = 1.0,
    ) -> None:
        super().__init__(weight=weight, start=start, stop=stop)
        if not beta > 0 or hard_negatives < 1:
            raise ValueError(
                f"c2f: need beta > 0 and hard_negatives >= 1, got {beta}, {hard_negatives}"
            )
        self.alpha, self.beta, self.hard_negatives = alpha, beta, hard_negatives

    def loss(self, learner, batch, features_a, features_b):
        rows = batch["same_garment"][:, None] & batch["positive_valid"]  # (B, P)
        if not rows.any():
            return None
        query = gather_points(features_a, batch["positive_a"])  # (B, P, D)
        scores = torch.einsum("bpd,bnd->bpn", query, features_b)  # (B, P, N)
        truth = gather_points(batch["flat_b"], batch["positive_b"])  # (B, P, 3)
        distance = torch.cdist(truth, batch["flat_b"])  # (B, P, N), m
        wrong = (distance > self.beta) & (scores > self.alpha)
        best = scores.argmax(-1, keepdim=True)  # (B, P, 1)
        mistakes = torch.gather(distance, 2, best)[..., 0] > self.beta  # (B, P)
        learner.log("train/c2f_mistake_rate", mistakes[rows].float().mean())
        k = min(self.hard_negatives, scores.shape[-1])
        masked = scores.detach().masked_fill(~wrong, float("-inf"))
        top, hard = masked.topk(k, dim=-1)  # (B, P, k)
        weights = torch.gather(distance, 2, hard) / self.beta * torch.isfinite(top)  # (B, P, k)
        rows = rows & torch.isfinite(top[..., 0])  # queries with at least one mistake
        if not rows.any():
            return None
        positive = gather_points(features_b, batch["positive_b"])[rows]  # (Q, D)
        negative = gather_points(features_b, hard)[rows]  # (Q, k, D)
        return weighted_info_nce(
            query[rows], positive, negative, weights[rows], temperature=learner.temperature
        )


class FewShotAdaptation(_PairPhase):
    """FA: after training, a few demonstrations of one task make its functional points match.

    Run by ``ugm-adapt`` (``ugm.learn.adapt``) as a short fit of a trained checkpoint, not in
    training. The demonstrations (``ugm.tasks.DemoSet``, 2 to 5 of them, on different garments
    and states) give, for each stage of the task, an observed cloud and the index of each of
    the stage's points in it. Each pair of the batch (``ugm.data.functional.FunctionalPairs``) is two demos
    of one stage: functional point i of one attracts point i of the other (InfoNCE, eq. 2 with
    functional points for skeleton points), negatives uniform over the other cloud but not
    within ``exclusion_radius`` of the positive. BatchNorm stays in eval mode (its running
    statistics frozen): a batch of a few demo clouds would otherwise overwrite what training
    learned from thousands.

    Args:
        demos: the task's demonstrations.
        negatives: negatives per functional point.
        exclusion_radius: no negative lies this close to its positive in the observed cloud, m.
        max_demo_error: a demonstrated point farther than this from its true place on the flat
            garment (its place was hidden) is left out, m.
        points: points per cloud in a pair (None: the smallest demo cloud's size).
        freeze_batchnorm: keep BatchNorm layers in eval mode.
        seed: seeds the pairs.
    """

    name, kind = "fa", FUNCTIONAL

    def __init__(
        self,
        *,
        demos: DemoSet,
        negatives: int = 150,
        exclusion_radius: float = 0.03,
        max_demo_error: float = 0.05,
        points: int | None = None,
        freeze_batchnorm: bool = True,
        weight: float = 1.0,
        start: float = 0.0,
        stop: float = 1.0,
        seed: int = 0,
    ) -> None:
        super().__init__(weight=weight, start=start, stop=stop)
        if not 2 <= len(demos.demos) <= 5:
            raise ValueError(
                f"fa: few-shot adaptation needs 2 to 5 demonstrations, the {demos.task!r} set "
                f"has {len(demos.demos)} (record more: ugm-demo shots=5)"
            )
        self.demos, self.freeze_batchnorm = demos, freeze_batchnorm
        self.clouds = [
            [(s.points, np.where(s.errors <= max_demo_error, s.indices, -1)) for s in d.stages]
            for d in demos.demos
        ]
        self.settings = {
            "negatives": negatives,
            "exclusion_radius": exclusion_radius,
            "points": points,
            "seed": seed,
        }
        self.pairs(length=1)  # checks the settings against the demos now

    def pairs(self, *, length: int) -> FunctionalPairs:
        """``length`` functional pairs of the demonstrations (the fit's training data)."""
        return FunctionalPairs(self.clouds, length=length, **self.settings)

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if self.freeze_batchnorm:  # Lightning puts the module in train mode: undo it for BN
            for module in pl_module.modules():
                if isinstance(module, torch.nn.modules.batchnorm._BatchNorm):
                    module.eval()


PHASES = {
    "cd": CrossDeformation,
    "co": CrossObject,
    "c2f": CoarseToFine,
}
"""The training phases (``conf/phase``); FA runs after training, in ``ugm-adapt``."""
