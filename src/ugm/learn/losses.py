"""Contrastive losses on point features (the paper's eqs. 1-3).

Features are unit vectors (``ugm.models.PointNet2`` output), so ``f_p . f_q`` is their cosine
similarity. Each query point ``p`` has one positive ``p'`` and M negatives ``p'_1 .. p'_M``.
Both losses compute in float32, also under ``torch.autocast``, through ``logsumexp``.
"""

from __future__ import annotations

import torch

REDUCTIONS = ("mean", "none")


def info_nce(
    query_features: torch.Tensor,
    positive_features: torch.Tensor,
    negative_features: torch.Tensor,
    *,
    temperature: float = 0.1,
    reduction: str = "mean",
) -> torch.Tensor:
    """InfoNCE (eqs. 1 and 2, L_CD and L_CO): pick the positive out of itself plus M negatives.

    Per query ``p``, with ``s(a, b) = f_a . f_b / temperature``::

        loss_p = -log( exp(s(p, p')) / (exp(s(p, p')) + sum_i exp(s(p, p'_i))) )

    The positive is in the denominator too, as in InfoNCE (the paper's equations list only the
    negatives there).

    Args:
        query_features: (P, D) features of the query points.
        positive_features: (P, D) features of each query's positive.
        negative_features: (P, M, D) features of each query's M negatives.
        temperature: tau > 0 (the paper's 0.1).
        reduction: "mean" (scalar over the P queries) or "none" ((P,) per query).

    Returns:
        The loss: a scalar for "mean", (P,) float32 for "none".
    """
    return weighted_info_nce(
        query_features,
        positive_features,
        negative_features,
        None,
        temperature=temperature,
        reduction=reduction,
    )


def weighted_info_nce(
    query_features: torch.Tensor,
    positive_features: torch.Tensor,
    negative_features: torch.Tensor,
    negative_weights: torch.Tensor | None,
    *,
    temperature: float = 0.1,
    reduction: str = "mean",
) -> torch.Tensor:
    """Distance-weighted InfoNCE (eq. 3, L_C2F), for the coarse-to-fine refinement.

    Each negative's term in the denominator is multiplied by its weight ``d_i`` (in the paper,
    the negative's distance to the true match on the flat garment, so farther mistakes weigh
    more); the positive's term is unweighted::

        loss_p = -log( exp(s(p, p')) / (exp(s(p, p')) + sum_i d_i * exp(s(p, p'_i))) )

    computed as ``logsumexp([s(p, p'), s(p, p'_i) + log d_i]) - s(p, p')``. A weight of 0 drops
    that negative; all weights 1 give :func:`info_nce`. Weights are constants: no gradient flows
    into them.

    Args:
        query_features: (P, D) features of the query points.
        positive_features: (P, D) features of each query's positive.
        negative_features: (P, M, D) features of each query's M negatives.
        negative_weights: (P, M) finite weights >= 0 (e.g. flat-state distances, m), or None
            for all ones.
        temperature: tau > 0.
        reduction: "mean" (scalar over the P queries) or "none" ((P,) per query).

    Returns:
        The loss: a scalar for "mean", (P,) float32 for "none".
    """
    _check_inputs(query_features, positive_features, negative_features, temperature, reduction)
    count, negatives = negative_features.shape[:2]
    if negative_weights is not None:
        if not isinstance(negative_weights, torch.Tensor) or negative_weights.shape != (
            count,
            negatives,
        ):
            shape = getattr(negative_weights, "shape", type(negative_weights))
            raise ValueError(
                f"negative_weights must be a (P, M) = ({count}, {negatives}) tensor, got {shape}"
            )
        weights = negative_weights.detach().float()
        if not bool(torch.isfinite(weights).all()) or bool((weights < 0).any()):
            raise ValueError("negative_weights must be finite and >= 0")
    with torch.autocast(query_features.device.type, enabled=False):
        query = query_features.float()
        positive = (query * positive_features.float()).sum(-1) / temperature  # (P,)
        negative = torch.einsum("pd,pmd->pm", query, negative_features.float()) / temperature
        if negative_weights is not None:
            negative = negative + weights.log()  # (P, M); log 0 = -inf drops the term
        logits = torch.cat([positive[:, None], negative], dim=1)  # (P, 1 + M)
        loss = torch.logsumexp(logits, dim=1) - positive  # (P,)
    return loss.mean() if reduction == "mean" else loss


def _check_inputs(query, positive, negatives, temperature, reduction) -> None:
    for name, value, ndim in (
        ("query_features", query, 2),
        ("positive_features", positive, 2),
        ("negative_features", negatives, 3),
    ):
        if not isinstance(value, torch.Tensor) or value.ndim != ndim:
            shape = tuple(value.shape) if isinstance(value, torch.Tensor) else type(value)
            raise ValueError(f"{name} must be a {ndim}-d tensor, got {shape}")
    count, dim = query.shape
    if positive.shape != (count, dim) or negatives.shape[0] != count or negatives.shape[2] != dim:
        raise ValueError(
            f"shapes disagree: query_features {tuple(query.shape)} (P, D), positive_features "
            f"{tuple(positive.shape)} (P, D), negative_features {tuple(negatives.shape)} (P, M, D)"
        )
    if count == 0:
        raise ValueError("query_features has no queries (P = 0)")
    if not temperature > 0:
        raise ValueError(f"temperature must be > 0, got {temperature!r}")
    if reduction not in REDUCTIONS:
        raise ValueError(f"reduction must be one of {REDUCTIONS}, got {reduction!r}")
