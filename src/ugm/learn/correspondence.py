"""Correspondence quality: predicted matches and their error on the flat garment.

For each query point (a pair's positive in cloud a) the predicted match is the most similar
point of cloud b; its error is the distance from the prediction to the true match, measured on
the target garment in its flat state. Pair kinds: ``deform`` and ``object`` (the pairs'
positives: same place of one garment, skeleton points of two) and ``object_dense`` (any point
of a cross-object pair whose template place is seen in the other cloud: its true match is the
point of b nearest to it in template coordinates). ``deform`` is also reported in two parts:
``deform_from_flat`` (one of the two clouds is the garment's flat state) and ``deform_moved``
(both are states after moves), whose difficulty differs, so that a split whose garments have
one move each (every deform pair from flat) compares with one whose garments have several.

Baselines: ``geometric`` (nearest point after centring and scaling both clouds) and ``nearest``
(nearest point in raw metric coordinates, no centring or scaling).
"""

from __future__ import annotations

import numpy as np
import torch

from ugm.data.pairs import DEFORM, DENSE_TEMPLATE_TOLERANCE, OBJECT
from ugm.models import normalize_cloud

# Query labels beyond the pair kinds (FUNCTIONAL is 2): dense queries from cross-object pairs,
# and the queries of deform pairs whose two clouds are both moved states (DEFORM: one is flat).
OBJECT_DENSE = 3
DEFORM_MOVED = 4
# Reported groups of query labels; "all" counts each positive once (no dense queries).
GROUPS = {
    "deform": (DEFORM, DEFORM_MOVED),
    "deform_from_flat": (DEFORM,),
    "deform_moved": (DEFORM_MOVED,),
    "object": (OBJECT,),
    "object_dense": (OBJECT_DENSE,),
    "all": (DEFORM, DEFORM_MOVED, OBJECT),
}


def _gather(values: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """values (B, N, C), index (B, P) -> (B, P, C)."""
    return torch.gather(values, 1, index[..., None].expand(-1, -1, values.shape[-1]))


def feature_matches(features_a, features_b, query_a) -> torch.Tensor:
    """(B, P) index into cloud b of the most similar point to each query of cloud a.

    Args:
        features_a, features_b: (B, N, D) unit features.
        query_a: (B, P) query indices into cloud a.
    """
    query = _gather(features_a, query_a)  # (B, P, D)
    return torch.einsum("bpd,bnd->bpn", query, features_b).argmax(-1)


def geometric_matches(points_a, points_b, query_a) -> torch.Tensor:
    """(B, P) the geometric baseline: the nearest point of b after centring and scaling both
    clouds (``normalize_cloud``, the network's own input normalisation)."""
    a, b = normalize_cloud(points_a)[0], normalize_cloud(points_b)[0]  # (B, N, 3)
    return torch.cdist(_gather(a, query_a), b).argmin(-1)


def nearest_matches(points_a, points_b, query_a) -> torch.Tensor:
    """(B, P) the raw metric baseline: the nearest point of b, coordinates as they are (m)."""
    return torch.cdist(_gather(points_a, query_a), points_b).argmin(-1)


def dense_object_queries(
    batch: dict, count: int, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Dense cross-object queries through the template frame: ``count`` random points of cloud a
    per pair, each with its true match in b (the point of b nearest in template coordinates).

    Returns:
        query_a (B, Q) int64 into a, truth_b (B, Q) int64 into b, valid (B, Q) bool: a
        cross-object pair, and b has a point within ``DENSE_TEMPLATE_TOLERANCE`` of the place.
    """
    B, N = batch["template_a"].shape[:2]
    query_a = torch.randint(N, (B, count), generator=generator).to(batch["template_a"].device)
    to_b = torch.cdist(_gather(batch["template_a"], query_a), batch["template_b"])  # (B, Q, N)
    nearest, truth_b = to_b.min(-1)
    valid = (nearest < DENSE_TEMPLATE_TOLERANCE) & (batch["kind"] == OBJECT)[:, None]
    return query_a, truth_b, valid


def match_errors(predicted_b, batch: dict, truth_b=None, valid=None, kind=None):
    """Errors (Q,) in metres on the target's flat garment and the label (Q,) of every valid
    query of the batch; ``predicted_b`` is (B, P). By default the queries are the batch's
    positives, labelled by their pair's kind (``DEFORM_MOVED`` for a deform pair without its
    flat state); ``truth_b`` and ``valid`` (B, P) give others, all labelled ``kind``."""
    if truth_b is None:
        truth_b, valid = batch["positive_b"], batch["positive_valid"]
        labels = batch["kind"]  # (B,)
        if "from_flat" in batch:
            moved = (labels == DEFORM) & ~batch["from_flat"]
            labels = torch.where(moved, torch.full_like(labels, DEFORM_MOVED), labels)
        kinds = labels[:, None].expand_as(valid)
    else:
        kinds = torch.full_like(truth_b, kind)
    truth = _gather(batch["flat_b"], truth_b)  # (B, P, 3)
    guess = _gather(batch["flat_b"], predicted_b)  # (B, P, 3)
    return (guess - truth).norm(dim=-1)[valid], kinds[valid]


BASELINES = {"geometric": geometric_matches, "nearest": nearest_matches}


def batch_errors(
    batch: dict,
    features: dict[str, tuple[torch.Tensor, torch.Tensor]],
    *,
    dense_queries: int = 0,
    generator: torch.Generator | None = None,
) -> tuple[dict[str, tuple[torch.Tensor, torch.Tensor]], torch.Tensor]:
    """Errors (Q,) m and kinds (Q,) of every method on one batch of pairs: each network in
    ``features`` (name -> (features_a, features_b), (B, N, D) each) and each of ``BASELINES``;
    the queries are the pairs' positives plus, with ``dense_queries`` > 0, that many dense
    cross-object queries per pair (``dense_object_queries``).

    Returns:
        ``{method: (errors, kinds)}``, and the target garment (Q,) int64 of every query, the
        same for every method (the batch's ``garment_b``; -1 where the batch has none), by
        which :func:`ratio_interval` resamples.
    """
    queries = [(batch["positive_a"], None, None, None)]
    masks = [batch["positive_valid"]]  # (B, P) each: which queries count
    if dense_queries > 0:
        query_a, truth_b, valid = dense_object_queries(batch, dense_queries, generator)
        queries.append((query_a, truth_b, valid, OBJECT_DENSE))
        masks.append(valid)
    matchers = {
        **{name: lambda q, f=f: feature_matches(f[0], f[1], q) for name, f in features.items()},
        **{
            name: lambda q, fn=fn: fn(batch["points_a"], batch["points_b"], q)
            for name, fn in BASELINES.items()
        },
    }
    out = {}
    for name, match in matchers.items():
        parts = [match_errors(match(q), batch, t, v, k) for q, t, v, k in queries]
        out[name] = (torch.cat([e for e, _ in parts]), torch.cat([k for _, k in parts]))
    garment = batch.get("garment_b")
    if garment is None:
        garment = torch.full_like(batch["kind"], -1)
    garments = torch.cat([garment[:, None].expand_as(mask)[mask] for mask in masks])  # (Q,)
    return out, garments


def ratio_interval(
    errors: np.ndarray,
    reference: np.ndarray,
    garments: np.ndarray,
    *,
    resamples: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """A method's mean error over a reference's on the same queries, with a bootstrap interval
    over garments: the garments are drawn again with replacement (all queries of a drawn
    garment kept), since queries of one garment share its states and are not independent.
    With a few held-out garments the interval is wide; a ratio is below the reference's where
    the interval's top is below 1.

    Args:
        errors, reference: (Q,) errors of the method and of the reference on the same queries.
        garments: (Q,) the target garment of each query.
        resamples: bootstrap draws.
        level: the interval's coverage.

    Returns:
        (ratio, low, high): the ratio of the two means and its interval's ends; nan for all
        three where the reference's errors sum to 0 or there are no queries.
    """
    errors, reference = np.asarray(errors, float), np.asarray(reference, float)
    if not len(errors) or reference.sum() <= 0:
        return (float("nan"),) * 3
    ids, garment_of = np.unique(garments, return_inverse=True)  # (G,), (Q,)
    own = np.bincount(garment_of, weights=errors, minlength=len(ids))  # (G,) summed errors
    ref = np.bincount(garment_of, weights=reference, minlength=len(ids))  # (G,)
    drawn = np.random.default_rng(seed).integers(len(ids), size=(resamples, len(ids)))  # (R, G)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = own[drawn].sum(axis=1) / ref[drawn].sum(axis=1)  # (R,)
    ratios = ratios[np.isfinite(ratios)]
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(ratios, [tail, 100 - tail]) if len(ratios) else (np.nan, np.nan)
    return float(own.sum() / ref.sum()), float(low), float(high)


def summarize(
    errors: np.ndarray, kinds: np.ndarray, prefix: str = "", groups=tuple(GROUPS)
) -> dict[str, float]:
    """Mean and median error (cm), the share within 2 cm and 5 cm and the query count of each of
    ``groups`` (names of ``GROUPS``) that has queries; ``errors`` (Q,) m, ``kinds`` (Q,) query
    labels."""
    out = {}
    for name in groups:
        labels = GROUPS[name]
        keep = np.isin(kinds, labels)
        if keep.any():
            e = errors[keep]
            out[f"{prefix}{name}/mean_error_cm"] = float(100 * e.mean())
            out[f"{prefix}{name}/median_error_cm"] = float(100 * np.median(e))
            out[f"{prefix}{name}/acc_2cm"] = float(np.mean(e < 0.02))
            out[f"{prefix}{name}/acc_5cm"] = float(np.mean(e < 0.05))
            out[f"{prefix}{name}/queries"] = int(keep.sum())
    return out
