"""The garment in a cloud in the table frame: the largest connected cluster of points above the
table, checked for being a whole garment in view."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ugm.act._src.cloud import CloudError

__all__ = ["GarmentOptions", "segment_garment"]


@dataclass(frozen=True)
class GarmentOptions:
    """How the garment is told from the table and what a usable garment is.

    Attributes:
        min_height: points higher than this above the table are candidates, m.
        max_height: ... and lower than this (arms, the camera rig and the like are higher), m.
        cluster_gap: candidates closer than about this join one cluster (voxels of this size,
            26-connected; at least 2.5 times the candidates' median spacing, so that a sparse
            cloud stays whole); the largest cluster is the garment, m.
        min_points: the garment has at least this many points.
        min_extent: the garment is at least this wide (largest side of its box on the table), m.
        edge_margin: a garment point this close to the edge of what the camera sees of the
            table and above it is cut off by the view (or hangs off the table), m.
        edge_fraction: ... an error once this fraction of the garment's points is there.
    """

    min_height: float = 0.003
    max_height: float = 0.5
    cluster_gap: float = 0.015
    min_points: int = 200
    min_extent: float = 0.1
    edge_margin: float = 0.01
    edge_fraction: float = 0.002


def segment_garment(table_points: np.ndarray, options: GarmentOptions, source: str) -> np.ndarray:
    """The garment's points.

    Args:
        table_points: (N, 3) finite points in the table frame, m.
        options: the segmentation settings.
        source: names the cloud in errors.

    Returns:
        (G,) int64 indices into ``table_points`` of the garment's points, ascending.

    Raises:
        CloudError: nothing above the table, a garment too small or too sparse, or one that
            reaches the edge of the view.
    """
    height = table_points[:, 2]
    candidates = np.flatnonzero((height > options.min_height) & (height < options.max_height))
    if len(candidates) == 0:
        below = int(np.sum(height < -options.min_height))
        raise CloudError(
            f"cloud {source}: no garment: no point between {options.min_height * 1000:g} mm and "
            f"{options.max_height:g} m above the table plane ({below} of {len(height)} points "
            "lie below it: with camera extrinsics, does camera_to_world's z point up and is "
            "table_height right?)"
        )
    labels = _clusters(table_points[candidates], _gap(table_points[candidates], options))
    counts = np.bincount(labels)
    garment = candidates[labels == counts.argmax()]
    g = table_points[garment]
    extent = float(np.max(g[:, :2].max(axis=0) - g[:, :2].min(axis=0)))
    if len(garment) < options.min_points:
        raise CloudError(
            f"cloud {source}: no garment: above the table are only {len(candidates)} scattered "
            f"points (the largest cluster has {len(garment)}, >= {options.min_points} needed)"
        )
    if extent < options.min_extent:
        raise CloudError(
            f"cloud {source}: garment too small: the largest cluster above the table is "
            f"{extent * 100:.1f} cm across (>= {options.min_extent * 100:g} cm needed); are the "
            "units right?"
        )
    near = _near_view_edge(table_points, g, options)
    if near > options.edge_fraction * len(garment):
        raise CloudError(
            f"cloud {source}: the garment is cut off: {near} of its {len(garment)} points lie "
            f"within {options.edge_margin * 100:g} cm of the edge of what the camera sees of the "
            "table; move the camera or the garment so that all of it is in view on the table"
        )
    return garment


def _gap(points: np.ndarray, options: GarmentOptions) -> float:
    """The clustering voxel size: ``cluster_gap``, or 2.5 median spacings if larger, m."""
    from scipy.spatial import cKDTree

    if len(points) < 2:
        return options.cluster_gap
    some = points if len(points) <= 20_000 else points[:: len(points) // 20_000]
    spacing, _ = cKDTree(points).query(some, k=2)
    return max(options.cluster_gap, 2.5 * float(np.median(spacing[:, 1])))


def _clusters(points: np.ndarray, gap: float) -> np.ndarray:
    """(N,) int labels of 26-connected clusters of occupied voxels of side ``gap``."""
    from scipy import ndimage

    cells = np.floor((points - points.min(axis=0)) / gap).astype(np.int64)
    shape = cells.max(axis=0) + 1
    if np.prod(shape) > 50_000_000:  # a huge sparse scene: keep only occupied voxels' labels
        raise CloudError(
            f"the points above the table span {shape * gap} m: crop the cloud to the workspace"
        )
    grid = np.zeros(shape, dtype=bool)
    grid[tuple(cells.T)] = True
    labelled, _ = ndimage.label(grid, structure=np.ones((3, 3, 3), dtype=bool))
    return labelled[tuple(cells.T)] - 1


def _near_view_edge(table_points: np.ndarray, garment: np.ndarray, options) -> int:
    """How many garment points lie within ``edge_margin`` of the boundary of the convex hull
    (on the table) of every point on or above the table: the edge of the view."""
    from scipy.spatial import ConvexHull, QhullError

    seen = table_points[
        (table_points[:, 2] > -options.min_height) & (table_points[:, 2] < options.max_height)
    ]
    try:
        hull = ConvexHull(seen[:, :2])
    except QhullError:
        return len(garment)
    # hull.equations: rows (a, b, c) with a x + b y + c <= 0 inside, (a, b) unit length
    inside = garment[:, :2] @ hull.equations[:, :2].T + hull.equations[:, 2]  # (G, F) <= 0
    return int(np.sum(inside.max(axis=1) > -options.edge_margin))
