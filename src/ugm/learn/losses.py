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


def cloud_info_nce(
    query_features: torch.Tensor,
    cloud_features: torch.Tensor,
    positive_index: torch.Tensor,
    excluded: torch.Tensor,
    valid: torch.Tensor,
    *,
    temperature: float = 0.1,
) -> torch.Tensor:
    """InfoNCE with every point of the other cloud as a candidate: per query, a softmax over
    the N points of its pair's cloud b, the true match the target, the points ``excluded``
    (e.g. those within a few cm of the true match) left out. Equal to :func:`info_nce` with
    all non-excluded points as the negatives, at the memory of one (P, N) score matrix.

    Args:
        query_features: (B, P, D) features of the query points.
        cloud_features: (B, N, D) features of every point of each pair's cloud b.
        positive_index: (B, P) int64 index of each query's true match in cloud b.
        excluded: (B, P, N) bool, points that are neither target nor negative (the target
            itself is never excluded).
        valid: (B, P) bool, queries that count.
        temperature: tau > 0.

    Returns:
        Scalar float32, the mean over valid queries.
    """
    if not temperature > 0:
        raise ValueError(f"temperature must be > 0, got {temperature!r}")
    B, P, _ = query_features.shape
    if cloud_features.shape[0] != B or positive_index.shape != (B, P) or valid.shape != (B, P):
        raise ValueError(
            f"shapes disagree: query_features {tuple(query_features.shape)} (B, P, D), "
            f"cloud_features {tuple(cloud_features.shape)} (B, N, D), positive_index "
            f"{tuple(positive_index.shape)} and valid {tuple(valid.shape)} (B, P)"
        )
    if excluded.shape != (B, P, cloud_features.shape[1]):
        raise ValueError(f"excluded must be (B, P, N), got {tuple(excluded.shape)}")
    if not bool(valid.any()):
        raise ValueError("cloud_info_nce: no valid query")
    with torch.autocast(query_features.device.type, enabled=False):
        logits = torch.einsum("bpd,bnd->bpn", query_features.float(), cloud_features.float())
        logits = logits / temperature  # (B, P, N)
        target = logits.gather(2, positive_index[..., None])[..., 0]  # (B, P)
        keep = ~excluded
        keep.scatter_(2, positive_index[..., None], True)  # the target always stays
        logits = logits.masked_fill(~keep, float("-inf"))
        loss = torch.logsumexp(logits, dim=2) - target  # (B, P)
    return loss[valid].mean()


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
