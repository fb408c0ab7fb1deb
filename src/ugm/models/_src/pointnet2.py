"""PointNet++ (single-scale grouping, segmentation version) giving unit-length per-point features.

Layout follows the reference backbone: four set-abstraction levels (1024/256/64/16 centres,
32 neighbours, MLPs [32,32,64] [64,64,128] [128,128,256] [256,256,512]), four feature-
propagation levels back to the input points, and a head Linear 128->512, BN, ReLU,
Linear(512,512), ReLU, Linear(512,512). Features are kept channels-last, (B, N, C), so every
shared MLP is a plain ``nn.Linear`` (equal to PointNet++'s 1x1 convolutions) and BatchNorm1d
over the flattened points.

Inputs are raw metric clouds. In the default ``frame="metric"`` each cloud is only centred at
its centroid (:func:`centre_cloud`): radii stay in metres, so a ball covers the same area of
cloth in every state, and the centred coordinates go into the first level as point features
beside the neighbour offsets, so the network sees where a point lies (cloth does not stretch:
its metric size is information, not noise). ``frame="unit"`` is the older frame, kept to read
old checkpoints: :func:`normalize_cloud` scales each cloud into the unit ball and only offsets
are seen, which makes the output exactly invariant to translation and scale.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from ugm.models._src.sampling import (
    _gather,
    ball_query,
    farthest_point_sample,
    interpolate_features,
)

# Set-abstraction and feature-propagation MLP widths of the reference SSG segmentation net.
SA_MLPS = ((32, 32, 64), (64, 64, 128), (128, 128, 256), (256, 256, 512))
FP_MLPS = ((256, 256), (256, 256), (256, 128), (128, 128, 128))  # coarsest level first
HEAD_WIDTH = 512
# Radii in metres (frame "metric"). The reference used 0.1/0.2/0.4/0.8 m on ~1.2 m garments;
# ours are 0.4-0.9 m across, so half of that keeps the same share of the garment per ball.
DEFAULT_RADII = (0.05, 0.1, 0.2, 0.4)
DEFAULT_CENTRES = (1024, 256, 64, 16)
FRAMES = ("metric", "unit")


def mirrored_left_right(points: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """Points mirrored left to right: across the vertical plane through each cloud's centroid
    normal to the table's x axis. One rule for the training pairs' augmentation
    (``data.pairs.mirror_augment``) and :class:`MirrorEnsemble`.

    Args:
        points: (..., N, 3) float points, m, a numpy array or a torch tensor.

    Returns:
        a new array or tensor of the same shape, type and dtype, m.
    """
    x = points[..., 0]  # (..., N)
    mirrored = points.copy() if isinstance(points, np.ndarray) else points.clone()
    mirrored[..., 0] = 2 * x.mean(axis=-1, keepdims=True) - x
    return mirrored


def centre_cloud(points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Moves each cloud's centroid to the origin, keeping metres (the ``"metric"`` frame).

    Args:
        points: (N, 3) or (B, N, 3) float points, m. Finite, N >= 1.

    Returns:
        centred: same shape, float32 (float64 stays float64), m; centre: (1, 3) or (B, 1, 3), m.
    """
    points = _check_cloud(points)
    centre = points.mean(dim=-2, keepdim=True)  # (B, 1, 3)
    return points - centre, centre


def _check_cloud(points: torch.Tensor) -> torch.Tensor:
    if not isinstance(points, torch.Tensor):
        raise TypeError(f"points must be a torch.Tensor, got {type(points).__name__}")
    if points.ndim not in (2, 3) or points.shape[-1] != 3:
        raise ValueError(f"points must have shape (N, 3) or (B, N, 3), got {tuple(points.shape)}")
    if points.shape[-2] == 0:
        raise ValueError("points is an empty cloud (N = 0)")
    if points.dtype != torch.float64:
        points = points.float()
    if not bool(torch.isfinite(points).all()):
        raise ValueError("points contains NaN or inf coordinates")
    return points


def normalize_cloud(points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Centres each cloud at its centroid and scales it so its farthest point is at distance 1.

    The one normalisation used at training and inference (:class:`PointNet2` calls it on its
    input). The centroid (mean of the points) is used rather than the bounding-box centre: it
    does not jump when a single boundary point appears or disappears between views.

    Args:
        points: (N, 3) or (B, N, 3) float points, m. Finite, N >= 1, not all identical.

    Returns:
        normalized: same shape as ``points``, float32 (float64 stays float64): (p - centre) / scale.
        centre: (1, 3) or (B, 1, 3) centroid, m.
        scale: (1, 1) or (B, 1, 1) largest distance from the centroid, m.
    """
    points, centre = centre_cloud(points)
    scale = points.norm(dim=-1, keepdim=True).amax(dim=-2, keepdim=True)  # (B, 1, 1)
    if bool((scale <= 1e-9).any()):
        raise ValueError("points has a cloud whose points all coincide (no extent to scale)")
    return points / scale, centre, scale


class _SharedMLP(nn.Sequential):
    """Per-point Linear(no bias) + BatchNorm + ReLU layers on the last axis of (..., C_in)."""

    def __init__(self, widths: Sequence[int]):
        layers = []
        for c_in, c_out in itertools.pairwise(widths):
            layers += [nn.Linear(c_in, c_out, bias=False), nn.BatchNorm1d(c_out), nn.ReLU(True)]
        super().__init__(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape
        x = x.reshape(-1, shape[-1])  # (M, C_in): BatchNorm1d normalises over all points
        return super().forward(x).reshape(*shape[:-1], -1)  # (..., C_out)


class _SetAbstraction(nn.Module):
    """Farthest-point centres, ball-query groups, shared MLP, max over each group."""

    def __init__(self, centres: int, radius: float, neighbours: int, widths: Sequence[int]):
        super().__init__()
        self.centres, self.radius, self.neighbours = centres, radius, neighbours
        self.mlp = _SharedMLP(widths)

    def forward(self, xyz: torch.Tensor, features: torch.Tensor | None):
        # xyz (B, N, 3) float32 normalised; features (B, N, C) or None
        centre_index = farthest_point_sample(xyz, self.centres)  # (B, S)
        centres = _gather(xyz, centre_index)  # (B, S, 3)
        group = ball_query(xyz, centres, self.radius, self.neighbours)  # (B, S, K)
        local = _gather(xyz, group) - centres[:, :, None, :]  # (B, S, K, 3)
        if features is not None:
            local = torch.cat([local.to(features.dtype), _gather(features, group)], dim=-1)
        return centres, self.mlp(local).amax(dim=2)  # (B, S, 3), (B, S, C_out)


class _FeaturePropagation(nn.Module):
    """Interpolates coarse features to the finer points, concatenates skip features, MLP."""

    def __init__(self, widths: Sequence[int]):
        super().__init__()
        self.mlp = _SharedMLP(widths)

    def forward(self, fine_xyz, coarse_xyz, fine_features, coarse_features):
        # fine_xyz (B, n, 3), coarse_xyz (B, m, 3), fine (B, n, C1) or None, coarse (B, m, C2)
        x = interpolate_features(fine_xyz, coarse_xyz, coarse_features)  # (B, n, C2)
        if fine_features is not None:
            x = torch.cat([x, fine_features.to(x.dtype)], dim=-1)  # (B, n, C2 + C1)
        return self.mlp(x)  # (B, n, C_out)


class PointNet2(nn.Module):
    """PointNet++ SSG segmentation backbone: raw metric clouds -> unit-length point features.

    Args:
        centres: centres per set-abstraction level, four decreasing ints, the last >= 3.
        radii: ball-query radius per level, m in the ``"metric"`` frame (in the ``"unit"``
            frame, fractions of the cloud's largest radius). Defaults suit 0.4-0.9 m garments
            at ~10,000 points.
        neighbours: points per ball (an int for every level, or four ints).
        feature_dim: length of each output feature.
        width: every set-abstraction and feature-propagation MLP's width times this int (1:
            the reference's 1.5 M parameters; 2: 4.4 M), the capacity knob
            for data sets the reference layout underfits. The head stays 512 wide.
        frame: ``"metric"`` (centred, metres, coordinates as point features) or ``"unit"``
            (centred and scaled into the unit ball, offsets only; checkpoints before 2026-12-16).

    Call it on (B, N, 3) float points in metres with N >= ``centres[0]``; it returns
    (B, N, feature_dim) float32 features of L2 norm 1, so a dot product is a cosine similarity.
    Works under ``torch.autocast`` (bfloat16); sampling and grouping always run in float32.
    """

    def __init__(
        self,
        *,
        centres: Sequence[int] = DEFAULT_CENTRES,
        radii: Sequence[float] = DEFAULT_RADII,
        neighbours: int | Sequence[int] = 32,
        feature_dim: int = 512,
        width: int = 1,
        frame: str = "metric",
    ):
        super().__init__()
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
        centres, radii = [int(c) for c in centres], [float(r) for r in radii]
        neighbours = [neighbours] * 4 if isinstance(neighbours, int) else list(neighbours)
        levels = len(SA_MLPS)
        if len(centres) != levels or len(radii) != levels or len(neighbours) != levels:
            raise ValueError(
                f"centres, radii and neighbours need {levels} values each, got "
                f"{len(centres)}, {len(radii)}, {len(neighbours)}"
            )
        if centres[-1] < 3 or any(a <= b for a, b in itertools.pairwise(centres)):
            raise ValueError(f"centres must decrease strictly and end at >= 3, got {centres}")
        if any(r <= 0 for r in radii):
            raise ValueError(f"radii must be > 0, got {radii}")
        if any(not 1 <= k <= c for k, c in zip(neighbours[1:], centres[:-1], strict=True)) or (
            neighbours[0] < 1
        ):
            raise ValueError(
                f"neighbours must be >= 1 and at most the previous level's centres, got "
                f"{neighbours} for centres {centres}"
            )
        if feature_dim < 1:
            raise ValueError(f"feature_dim must be >= 1, got {feature_dim}")
        if isinstance(width, bool) or not isinstance(width, int) or width < 1:
            raise ValueError(
                f"width must be an int >= 1 (a multiple of the MLP widths), got {width!r}"
            )
        self.centres, self.radii, self.neighbours = tuple(centres), tuple(radii), tuple(neighbours)
        self.feature_dim, self.width, self.frame = feature_dim, width, frame
        sa_mlps = [[c * width for c in mlp] for mlp in SA_MLPS]
        fp_mlps = [[c * width for c in mlp] for mlp in FP_MLPS]

        # offsets (+ features) per level; in the metric frame the input points' feature is
        # their centred position
        first = 6 if frame == "metric" else 3
        in_channels = [first] + [mlp[-1] + 3 for mlp in sa_mlps[:-1]]
        self.set_abstractions = nn.ModuleList(
            _SetAbstraction(c, r, k, (c_in, *mlp))
            for c, r, k, c_in, mlp in zip(
                centres, radii, neighbours, in_channels, sa_mlps, strict=True
            )
        )
        skip = [mlp[-1] for mlp in sa_mlps]  # channels at levels 1..4
        fp_in = [skip[3] + skip[2], fp_mlps[0][-1] + skip[1], fp_mlps[1][-1] + skip[0]]
        fp_in.append(fp_mlps[2][-1] + (3 if frame == "metric" else 0))  # + input positions
        self.feature_propagations = nn.ModuleList(
            _FeaturePropagation((c_in, *mlp)) for c_in, mlp in zip(fp_in, fp_mlps, strict=True)
        )
        self.head = nn.Sequential(
            nn.Linear(fp_mlps[-1][-1], HEAD_WIDTH),  # the reference's Conv1d 128 -> 512
            nn.BatchNorm1d(HEAD_WIDTH),
            nn.ReLU(True),
            nn.Linear(HEAD_WIDTH, HEAD_WIDTH),
            nn.ReLU(True),
            nn.Linear(HEAD_WIDTH, feature_dim),
        )

    @property
    def min_points(self) -> int:
        """The fewest points a cloud may have (``centres[0]``)."""
        return self.centres[0]

    def input_frame(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The clouds (B, N, 3) as the first level sees them: (B, N, 3) float32 positions in
        the network's frame, and the input points' features ((B, N, 3) centred positions, m, in
        the metric frame; None in the unit frame)."""
        if self.frame == "metric":
            xyz, _ = centre_cloud(points.float())  # (B, N, 3) float32, m, centroid at 0
            return xyz, xyz
        return normalize_cloud(points.float())[0], None  # (B, N, 3) unit ball, no features

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """(B, N, 3) float points, m -> (B, N, feature_dim) float32 unit-length features."""
        if not isinstance(points, torch.Tensor) or points.ndim != 3 or points.shape[-1] != 3:
            shape = tuple(points.shape) if isinstance(points, torch.Tensor) else type(points)
            raise ValueError(f"points must be a (B, N, 3) tensor, got {shape}")
        if points.shape[1] < self.min_points:
            raise ValueError(
                f"points has N={points.shape[1]} points per cloud; PointNet2 needs at least "
                f"{self.min_points} (centres[0])"
            )
        xyz, position = self.input_frame(points)
        levels_xyz, levels_features = [xyz], [position]
        for sa in self.set_abstractions:
            centres, features = sa(levels_xyz[-1], levels_features[-1])
            levels_xyz.append(centres)  # (B, S_l, 3)
            levels_features.append(features)  # (B, S_l, C_l)
        x = levels_features[-1]
        for level, fp in zip((3, 2, 1, 0), self.feature_propagations, strict=True):
            x = fp(levels_xyz[level], levels_xyz[level + 1], levels_features[level], x)
        batch, count, channels = x.shape
        x = self.head(x.reshape(batch * count, channels)).reshape(batch, count, -1)
        # float32 norm and quotient, while autograd keeps x in its own (autocast) dtype
        norm = torch.linalg.vector_norm(x, dim=-1, keepdim=True, dtype=torch.float32)  # (B, N, 1)
        return x / norm.clamp_min(1e-12)  # (B, N, feature_dim) float32


class MirrorEnsemble(nn.Module):
    """A network's features of a cloud beside its features of the same cloud mirrored left to
    right (across the vertical plane through the cloud's centroid normal to the table's x axis):
    a test-time ensemble for mirror-symmetric garments. The cosine of two such features is the
    mean of the network's cosines on the clouds and on their mirrors, so matching, tasks and
    metrics take it as any descriptor. Measured (docs/benchmarks.md, issue 12): -2 to -11% on
    held-out deformation pairs, but +6% on the skeleton places across garments and fewer folds
    done by ``policy=ours`` on one lease's checkpoint; off by default. Twice the inference.

    Args:
        model: the network, (B, N, 3) m -> (B, N, D) unit features.
    """

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """points (B, N, 3) float32, m -> (B, N, 2 D) float32 unit-length features."""
        mirrored = mirrored_left_right(points)  # (B, N, 3)
        both = torch.cat([self.model(points), self.model(mirrored)], dim=-1)  # (B, N, 2D)
        return both / 2**0.5


def match_features(
    query_features: torch.Tensor, cloud_features: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """For each query feature, the cloud point of highest cosine similarity.

    Args:
        query_features: (Q, D) or (B, Q, D) unit-length features (e.g. of demonstration points).
        cloud_features: (N, D) or (B, N, D) unit-length features of one observed cloud each.

    Returns:
        indices (Q,) or (B, Q) int64 into N, and their similarities (same shape), in [-1, 1].
    """
    if query_features.ndim != cloud_features.ndim or query_features.ndim not in (2, 3):
        raise ValueError(
            f"query_features {tuple(query_features.shape)} and cloud_features "
            f"{tuple(cloud_features.shape)} must both be (Q, D)/(N, D) or (B, Q, D)/(B, N, D)"
        )
    if query_features.shape[-1] != cloud_features.shape[-1] or cloud_features.shape[-2] == 0:
        raise ValueError(
            f"feature lengths differ or the cloud is empty: query_features "
            f"{tuple(query_features.shape)}, cloud_features {tuple(cloud_features.shape)}"
        )
    similarity = query_features @ cloud_features.transpose(-1, -2)  # (..., Q, N)
    best = similarity.max(dim=-1)
    return best.indices, best.values
