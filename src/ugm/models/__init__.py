"""The correspondence network: a PointNet++ backbone mapping raw garment point clouds (m) to
unit-length per-point features, with its sampling and grouping operators."""

from ugm.models._src.pointnet2 import (
    MirrorEnsemble,
    PointNet2,
    centre_cloud,
    match_features,
    mirrored_left_right,
    normalize_cloud,
)
from ugm.models._src.sampling import (
    ball_query,
    farthest_point_sample,
    interpolate_features,
    three_nn,
    triton_available,
)

__all__ = [
    "MirrorEnsemble",
    "PointNet2",
    "ball_query",
    "centre_cloud",
    "farthest_point_sample",
    "interpolate_features",
    "match_features",
    "mirrored_left_right",
    "normalize_cloud",
    "three_nn",
    "triton_available",
]
