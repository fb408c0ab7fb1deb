"""Point-cloud sampling and grouping for PointNet++: farthest point sampling, ball query and
three-nearest-neighbour interpolation.

Farthest point sampling and ball query have two implementations that return the same indices:
a Triton kernel (``triton_sampling.py``), used for CUDA tensors when Triton imports, and a
vectorised torch fallback used everywhere else. Neither loops over points in Python; the torch
farthest point sampling loops over the sampled centres, with batched tensor ops per centre.
All distance arithmetic runs in float32, also under ``torch.autocast``.
"""

from __future__ import annotations

import functools

import torch

BACKENDS = ("auto", "triton", "torch")


def _chunk_elements(device: torch.device) -> int:
    """Elements of the largest temporary a torch fallback builds at once: cache-sized on a CPU
    (2**18 floats, 1 MiB), 256 MiB on a GPU (few launches, bounded memory)."""
    return 2**26 if device.type == "cuda" else 2**18


def _check_points(name: str, points: torch.Tensor) -> None:
    if not isinstance(points, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(points).__name__}")
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (B, N, 3), got {tuple(points.shape)}")
    if not points.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor, got {points.dtype}")


@functools.cache
def triton_available() -> bool:
    """True when the Triton kernels can be imported (Triton installed)."""
    try:
        import triton  # noqa: F401
    except ImportError:
        return False
    return True


def _use_triton(points: torch.Tensor, backend: str) -> bool:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "torch":
        return False
    usable = points.is_cuda and triton_available()
    if backend == "triton" and not usable:
        raise ValueError("backend='triton' needs a CUDA tensor and an importable triton")
    return usable


def farthest_point_sample(points: torch.Tensor, n: int, *, backend: str = "auto") -> torch.Tensor:
    """Iterative farthest point sampling, starting from point 0 of each cloud.

    Args:
        points: (B, N, 3) float point clouds (any unit; distances are compared, not used).
        n: number of points to sample per cloud, 1 <= n <= N.
        backend: "auto" (Triton for CUDA tensors when available, else torch), "triton" or "torch".

    Returns:
        (B, n) int64 indices into N, in sampling order; index 0 comes first. Each next point is
        the one farthest (squared Euclidean distance) from all points chosen so far; ties go to
        the lowest index.
    """
    _check_points("points", points)
    count = points.shape[1]
    if not isinstance(n, int) or not 1 <= n <= count:
        raise ValueError(f"n must be an int in [1, N={count}], got {n!r}")
    points = points.detach().float().contiguous()
    if _use_triton(points, backend):
        from ugm.models._src.triton_sampling import farthest_point_sample_triton

        return farthest_point_sample_triton(points, n)
    return _farthest_point_sample_torch(points, n)


def _squared_distances(planes: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    """planes (3, B, N) coordinate planes, centres (B, S, 3) -> (B, S, N) squared distances,
    summed as (dx*dx + dy*dy) + dz*dz, the Triton kernels' float32 arithmetic."""
    total = None
    for axis in range(3):
        d = planes[axis][:, None, :] - centres[:, :, axis, None]  # (B, S, N)
        d = d.mul_(d)
        total = d if total is None else total.add_(d)
    return total


def _farthest_point_sample_torch(points: torch.Tensor, n: int) -> torch.Tensor:
    batch, count, _ = points.shape
    planes = points.permute(2, 0, 1).contiguous()  # (3, B, N)
    rows = torch.arange(batch, device=points.device)
    chosen = torch.zeros(batch, n, dtype=torch.long, device=points.device)  # (B, n)
    nearest = torch.full((batch, count), torch.inf, device=points.device)  # (B, N) sq. dist
    last = torch.zeros(batch, dtype=torch.long, device=points.device)  # (B,)
    for i in range(1, n):
        distances = _squared_distances(planes, points[rows, last][:, None, :])[:, 0]  # (B, N)
        nearest = torch.minimum(nearest, distances)
        last = nearest.argmax(-1)  # (B,) first maximum = lowest index
        chosen[:, i] = last
    return chosen


def ball_query(
    points: torch.Tensor,
    centres: torch.Tensor,
    radius: float,
    k: int,
    *,
    backend: str = "auto",
) -> torch.Tensor:
    """The first ``k`` points (in index order) within ``radius`` of each centre.

    Same rule as PointNet++'s CUDA ``ball_query``: a point counts when its squared distance is
    strictly below ``radius**2``; when fewer than ``k`` are found, the remaining slots repeat the
    first one found; a centre with no point in range gets index 0 in every slot.

    Args:
        points: (B, N, 3) float point clouds.
        centres: (B, S, 3) float query centres (usually a subset of ``points``).
        radius: ball radius, > 0, in the unit of ``points``.
        k: neighbours per centre, >= 1 (may exceed N; slots are then padded).
        backend: "auto", "triton" or "torch", as for :func:`farthest_point_sample`.

    Returns:
        (B, S, k) int64 indices into N.
    """
    _check_points("points", points)
    _check_points("centres", centres)
    if centres.shape[0] != points.shape[0] or centres.device != points.device:
        raise ValueError(
            f"centres {tuple(centres.shape)} on {centres.device} must share batch size and device "
            f"with points {tuple(points.shape)} on {points.device}"
        )
    if not radius > 0:
        raise ValueError(f"radius must be > 0, got {radius!r}")
    if not isinstance(k, int) or k < 1:
        raise ValueError(f"k must be an int >= 1, got {k!r}")
    points = points.detach().float().contiguous()
    centres = centres.detach().float().contiguous()
    if _use_triton(points, backend):
        from ugm.models._src.triton_sampling import ball_query_triton

        return ball_query_triton(points, centres, float(radius), k)
    return _ball_query_torch(points, centres, float(radius), k)


def _ball_query_torch(points: torch.Tensor, centres: torch.Tensor, radius: float, k: int):
    batch, count, _ = points.shape
    found_max = min(k, count)
    planes = points.permute(2, 0, 1).contiguous()  # (3, B, N)
    order = torch.arange(count, dtype=torch.int32, device=points.device)  # (N,)
    step = max(1, _chunk_elements(points.device) // (batch * count))  # centres per chunk
    parts = []
    for start in range(0, centres.shape[1], step):
        chunk = centres[:, start : start + step]  # (B, s, 3)
        inside = _squared_distances(planes, chunk) < radius * radius  # (B, s, N)
        key = torch.where(inside, order, count)  # index if inside, else N (after every index)
        first_k = key.topk(found_max, dim=-1, largest=False, sorted=True).values  # (B, s, kk)
        parts.append(first_k)
    index = torch.cat(parts, dim=1).long()  # (B, S, min(k, N)), N where not found
    if found_max < k:
        pad = index.new_full((*index.shape[:2], k - found_max), count)
        index = torch.cat([index, pad], dim=-1)  # (B, S, k)
    first = index[..., :1]
    first = torch.where(first == count, 0, first)  # no point in range: index 0
    return torch.where(index == count, first, index)


def three_nn(query: torch.Tensor, reference: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The three nearest reference points of each query point (no gradient).

    Args:
        query: (B, n, 3) float points.
        reference: (B, m, 3) float points, m >= 3.

    Returns:
        distances (B, n, 3) float32 Euclidean distances, ascending, and indices (B, n, 3) int64
        into m. Works in chunks of query points, so memory stays near 64 MiB per chunk whatever
        n x m is (10,000 x 1,024 per cloud at the finest PointNet++ level).
    """
    _check_points("query", query)
    _check_points("reference", reference)
    if reference.shape[0] != query.shape[0] or reference.shape[1] < 3:
        raise ValueError(
            f"reference {tuple(reference.shape)} must have query's batch size "
            f"({query.shape[0]}) and at least 3 points"
        )
    batch, count, _ = query.shape
    step = max(1, _chunk_elements(query.device) // (batch * reference.shape[1]))
    distances, indices = [], []
    with torch.no_grad(), torch.autocast(query.device.type, enabled=False):
        query, reference = query.float(), reference.float()
        for start in range(0, count, step):
            chunk = query[:, start : start + step]  # (B, c, 3)
            nearest = torch.cdist(chunk, reference).topk(3, dim=-1, largest=False).indices
            neighbours = _gather(reference, nearest)  # (B, c, 3, 3)
            distances.append((neighbours - chunk[:, :, None, :]).norm(dim=-1))  # exact (B, c, 3)
            indices.append(nearest)
    return torch.cat(distances, dim=1), torch.cat(indices, dim=1)


def interpolate_features(
    query: torch.Tensor, reference: torch.Tensor, features: torch.Tensor
) -> torch.Tensor:
    """Inverse-distance-weighted mean of the three nearest reference points' features.

    Args:
        query: (B, n, 3) float points to interpolate at.
        reference: (B, m, 3) float points carrying ``features``, m >= 3.
        features: (B, m, C) features of ``reference`` (differentiable).

    Returns:
        (B, n, C) features, in ``features``' dtype. Weights are 1 / (distance + 1e-8),
        normalised to sum to 1 (PointNet++'s feature propagation).
    """
    if features.ndim != 3 or features.shape[:2] != reference.shape[:2]:
        raise ValueError(
            f"features must have shape (B, m, C) = {tuple(reference.shape[:2])} + (C,), "
            f"got {tuple(features.shape)}"
        )
    distances, indices = three_nn(query, reference)  # (B, n, 3) each
    weights = 1.0 / (distances + 1e-8)
    weights = (weights / weights.sum(-1, keepdim=True)).to(features.dtype)  # (B, n, 3)
    neighbours = _gather(features, indices)  # (B, n, 3, C)
    return (neighbours * weights[..., None]).sum(2)  # (B, n, C)


def _gather(values: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """values (B, N, C), index (B, *shape) int64 -> (B, *shape, C) = values[b, index[b, ...]]."""
    batch, _, channels = values.shape
    flat = index.reshape(batch, -1, 1).expand(-1, -1, channels)  # (B, L, C)
    return values.gather(1, flat).reshape(*index.shape, channels)
