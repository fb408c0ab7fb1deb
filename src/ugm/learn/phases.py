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
from ugm.learn.losses import cloud_info_nce, info_nce, weighted_info_nce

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
    """InfoNCE over the batch's pairs of one kind (CD and CO share it).

    Args:
        negatives: ``"sampled"``: the pairs' drawn negatives (``pairs.negatives`` per positive,
            as in the paper); ``"all"``: every point of the other cloud farther than
            ``pairs.negative_radius`` from the true match on the flat garment (a softmax over
            the whole cloud: far more signal per forward pass at the same memory).
    """

    kind: int
    NEGATIVES = ("sampled", "all")

    def __init__(self, *, negatives: str = "sampled", **schedule) -> None:
        super().__init__(**schedule)
        if negatives not in self.NEGATIVES:
            raise ValueError(
                f"{self.name}: negatives must be one of {self.NEGATIVES}, got {negatives!r}"
            )
        self.negatives = negatives

    def loss(self, learner, batch, features_a, features_b):
        rows = (batch["kind"] == self.kind)[:, None] & batch["positive_valid"]  # (B, P)
        if not rows.any():
            return None
        if self.negatives == "all":
            pairs = rows.any(dim=1)  # (B,)
            radius = float((learner.hparams.get("pairs") or {}).get("negative_radius", 0.03))
            truth = gather_points(batch["flat_b"], batch["positive_b"])[pairs]  # (b, P, 3)
            near = torch.cdist(truth, batch["flat_b"][pairs]) <= radius  # (b, P, N)
            return cloud_info_nce(
                gather_points(features_a, batch["positive_a"])[pairs],  # (b, P, D)
                features_b[pairs],  # (b, N, D)
                batch["positive_b"][pairs],
                near,
                rows[pairs],
                temperature=learner.temperature,
            )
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
    """C2F (eq. 3): the model's own mistakes, mined online on same-garment pairs, as queries
    with distance-weighted hard negatives.

    Per same-garment pair, ``candidates`` random points of cloud a that have a true match in b
    (a point of b within the pairs' ``match_tolerance`` on the flat garment) are matched by the
    current model; a mistake is a query whose best match lies farther than ``beta`` from the
    true match on the flat garment. Up to ``mistakes`` of them, plus ``random_queries`` random
    candidates (so what is right stays right), are the queries. Each query's negatives are the
    ``hard_negatives`` points of b scoring highest among those above ``alpha`` (cosine) and
    farther than ``beta`` from the true match, each weighted by that flat distance in units of
    ``beta`` (farther mistakes cost more, as in the paper's equation). The offline CD and CO
    terms go on beside it. Logs the share of candidates that are mistakes.

    The authors' code took up to 500 mistakes and 200 random queries a pair and compared a
    squared distance with 0.05 in their units; here the bound is a distance in metres (5 cm,
    the accuracy the metrics grade at) and the query counts are smaller so that a batch of 32
    pairs x 10,000 points fits one GPU.

    Args:
        alpha: score above which a wrong point counts, cosine similarity.
        beta: flat-garment distance beyond which a match is wrong, m.
        hard_negatives: negatives kept per query.
        candidates: points of cloud a matched per pair to find the mistakes.
        mistakes: mistaken queries kept per pair, the most confident mistakes first.
        random_queries: random candidate queries added per pair.
    """

    name, pair_kind = "c2f", "deform"

    def __init__(
        self,
        *,
        alpha: float = 0.5,
        beta: float = 0.05,
        hard_negatives: int = 150,
        candidates: int = 1024,
        mistakes: int = 128,
        random_queries: int = 64,
        weight: float = 1.0,
        start: float = 0.8,
        stop: float = 1.0,
    ) -> None:
        super().__init__(weight=weight, start=start, stop=stop)
        if not beta > 0 or min(hard_negatives, candidates) < 1 or min(mistakes, random_queries) < 0:
            raise ValueError(
                f"c2f: need beta > 0, hard_negatives >= 1, candidates >= 1, mistakes >= 0, "
                f"random_queries >= 0; got {beta}, {hard_negatives}, {candidates}, {mistakes}, "
                f"{random_queries}"
            )
        self.alpha, self.beta, self.hard_negatives = alpha, beta, hard_negatives
        self.candidates, self.mistakes, self.random_queries = candidates, mistakes, random_queries

    def loss(self, learner, batch, features_a, features_b):
        tolerance = float((learner.hparams.get("pairs") or {}).get("match_tolerance", 0.005))
        queries, positives, negatives, weights = [], [], [], []
        found = tried = 0
        for b in torch.nonzero(batch["same_garment"]).flatten().tolist():
            mined = self._mine(
                features_a[b], features_b[b], batch["flat_a"][b], batch["flat_b"][b], tolerance
            )
            if mined is None:
                continue
            query, truth, hard, weight, n_mistakes, n_candidates = mined
            found, tried = found + n_mistakes, tried + n_candidates
            queries.append(features_a[b, query])  # (Q, D)
            positives.append(features_b[b, truth])  # (Q, D)
            negatives.append(features_b[b, hard])  # (Q, k, D)
            weights.append(weight)  # (Q, k)
        if tried:
            learner.log("train/c2f_mistake_rate", found / tried)
        if not queries:
            return None
        return weighted_info_nce(
            torch.cat(queries),
            torch.cat(positives),
            torch.cat(negatives),
            torch.cat(weights),
            temperature=learner.temperature,
        )

    @torch.no_grad()
    def _mine(self, features_a, features_b, flat_a, flat_b, tolerance):
        """One pair's queries (Q,), true matches (Q,), hard negatives (Q, k), their weights
        (Q, k), and how many of how many candidates were mistakes; None if it has none."""
        N = flat_a.shape[0]
        device = flat_a.device
        candidate = torch.randperm(N, device=device)[: self.candidates]  # (C,)
        to_b = torch.cdist(flat_a[candidate], flat_b)  # (C, N), m on the flat garment
        nearest, truth = to_b.min(-1)  # (C,)
        has_match = nearest < tolerance
        candidate, truth = candidate[has_match], truth[has_match]
        if not len(candidate):
            return None
        scores = features_a[candidate] @ features_b.T  # (C, N) cosine
        distance = torch.cdist(flat_b[truth], flat_b)  # (C, N): from each true match, m
        best = scores.argmax(-1)  # (C,)
        mistaken = distance.gather(1, best[:, None])[:, 0] > self.beta  # (C,)
        wrong = (distance > self.beta) & (scores > self.alpha)  # (C, N)
        mistake_rows = torch.nonzero(mistaken).flatten()
        worst = scores.gather(1, best[:, None])[mistake_rows, 0].argsort(descending=True)
        keep = mistake_rows[worst[: self.mistakes]]
        others = torch.randperm(len(candidate), device=device)[: self.random_queries]
        rows = torch.unique(torch.cat([keep, others]))
        k = min(self.hard_negatives, N)
        masked = scores[rows].float().masked_fill(~wrong[rows], float("-inf"))  # (Q, N)
        top, hard = masked.topk(k, dim=-1)  # (Q, k)
        usable = torch.isfinite(top[:, 0])  # queries with at least one wrong point
        if not usable.any():
            return None
        rows, top, hard = rows[usable], top[usable], hard[usable]
        weight = distance[rows].gather(1, hard) / self.beta * torch.isfinite(top)  # (Q, k)
        return candidate[rows], truth[rows], hard, weight, int(mistaken.sum()), len(candidate)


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
