"""Correspondence quality: predicted matches and their error on the flat garment.

For each query point (a pair's positive in cloud a) the predicted match is the most similar
point of cloud b; its error is the distance from the prediction to the true match, measured on
the target garment in its flat state.
"""

from __future__ import annotations

import numpy as np
import torch

from ugm.data.pairs import DEFORM, OBJECT
from ugm.models import normalize_cloud

KIND_NAMES = {DEFORM: "deform", OBJECT: "object"}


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


def match_errors(predicted_b, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """Errors (Q,) in metres on the target's flat garment and the pair kind (Q,) of every
    valid query of the batch; ``predicted_b`` is (B, P)."""
    truth = _gather(batch["flat_b"], batch["positive_b"])  # (B, P, 3)
    guess = _gather(batch["flat_b"], predicted_b)  # (B, P, 3)
    valid = batch["positive_valid"]
    kinds = batch["kind"][:, None].expand_as(valid)
    return (guess - truth).norm(dim=-1)[valid], kinds[valid]


def summarize(errors: np.ndarray, kinds: np.ndarray, prefix: str = "") -> dict[str, float]:
    """Mean error (cm) and the share within 2 cm and 5 cm, per pair kind and over all."""
    out = {}
    groups = {name: kinds == kind for kind, name in KIND_NAMES.items()}
    groups["all"] = np.ones_like(kinds, dtype=bool)
    for name, keep in groups.items():
        if keep.any():
            e = errors[keep]
            out[f"{prefix}{name}/mean_error_cm"] = float(100 * e.mean())
            out[f"{prefix}{name}/acc_2cm"] = float(np.mean(e < 0.02))
            out[f"{prefix}{name}/acc_5cm"] = float(np.mean(e < 0.05))
            out[f"{prefix}{name}/queries"] = int(keep.sum())
    return out
