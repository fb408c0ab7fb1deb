"""The table frame: where a camera's cloud meets ugm's world (metres, z up, the table at z = 0),
from the camera's extrinsics or from the table plane found in the cloud."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ugm.act._src.cloud import CloudError

__all__ = ["PlaneOptions", "TableFrame", "extrinsics_frame", "find_table", "read_extrinsics"]


@dataclass(frozen=True)
class TableFrame:
    """A rigid map with a unit change from the input cloud's frame to the table frame.

    ``table = rotation @ (scale * p) + translation`` for a point ``p`` of the input cloud (its
    units), giving metres in a frame with the table plane at z = 0 and z pointing up, away from
    the table (the frame the simulator, the demonstrations and the network use).

    Attributes:
        rotation: (3, 3) float64 proper rotation.
        translation: (3,) float64, m.
        scale: metres per input unit (1 or 0.001).
        source: ``"extrinsics"`` or ``"plane fit"``.
    """

    rotation: np.ndarray
    translation: np.ndarray
    scale: float
    source: str

    def to_table(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) input points (input units) -> (N, 3) float64 table-frame points, m."""
        p = self.scale * np.asarray(points, dtype=np.float64)
        return p @ self.rotation.T + self.translation

    def to_input(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) table-frame points, m -> (N, 3) float64 points in the input frame and units."""
        p = np.asarray(points, dtype=np.float64) - self.translation
        return (p @ self.rotation) / self.scale

    def matrix(self) -> np.ndarray:
        """(4, 4) float64 homogeneous input -> table map (the scale in its upper-left block)."""
        out = np.eye(4)
        out[:3, :3] = self.rotation * self.scale
        out[:3, 3] = self.translation
        return out

    def plane_in_input(self) -> tuple[np.ndarray, float]:
        """The table plane in the input frame: unit normal n (pointing up) and offset d (input
        units) with ``n @ p + d = 0`` on the table."""
        normal = self.rotation[2]
        return normal, float(self.translation[2] / self.scale)


def read_extrinsics(path: str | os.PathLike, scale: float) -> TableFrame:
    """A :class:`TableFrame` from a JSON file of the camera's pose.

    The file holds ``camera_to_world``: a 4x4 (or 3x4) matrix taking the cloud's points into a
    world frame with z up, its translation in metres (or in ``"units": "mm"``); and optionally
    ``table_height``: the table's z in that world frame (same units as the translation,
    default 0).

    Args:
        path: the JSON file.
        scale: metres per unit of the cloud.

    Raises:
        CloudError: a missing file, bad JSON, a matrix of the wrong shape or not a rotation.
    """
    path = Path(path)
    if not path.is_file():
        raise CloudError(f"camera extrinsics {str(path)!r} do not exist")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise CloudError(f"camera extrinsics {str(path)!r} are not JSON: {err}") from err
    if not isinstance(data, dict) or "camera_to_world" not in data:
        raise CloudError(
            f"camera extrinsics {str(path)!r} need a 'camera_to_world' 4x4 matrix (z up, m)"
        )
    units = data.get("units", "m")
    if units not in ("m", "mm"):
        raise CloudError(f"camera extrinsics {str(path)!r}: units {units!r}, valid are m, mm")
    per_unit = 1.0 if units == "m" else 1.0e-3
    try:
        table_height = float(data.get("table_height", 0.0)) * per_unit
    except (TypeError, ValueError) as err:
        raise CloudError(f"camera extrinsics {str(path)!r}: table_height: {err}") from err
    return extrinsics_frame(
        data["camera_to_world"],
        scale,
        table_height=table_height,
        translation_scale=per_unit,
        source=f"camera extrinsics {str(path)!r}",
    )


def extrinsics_frame(
    camera_to_world,
    scale: float,
    *,
    table_height: float = 0.0,
    translation_scale: float = 1.0,
    source: str = "camera_to_world",
) -> TableFrame:
    """A :class:`TableFrame` from the camera's pose: ``camera_to_world`` (4, 4) or (3, 4), a
    rigid map into a world frame with z up whose translation times ``translation_scale`` is
    in metres, and the table's height ``table_height`` (m) in that frame.

    Raises:
        CloudError: a matrix of the wrong shape, not finite, or not a rotation.
    """
    try:
        matrix = np.asarray(camera_to_world, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise CloudError(f"{source}: camera_to_world is not a matrix of numbers: {err}") from err
    if matrix.shape not in ((4, 4), (3, 4)) or not np.all(np.isfinite(matrix)):
        raise CloudError(
            f"{source}: camera_to_world must be a finite 4x4 or 3x4 matrix, got shape "
            f"{matrix.shape}"
        )
    rotation = matrix[:3, :3]
    if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-4) or np.linalg.det(rotation) < 0:
        raise CloudError(
            f"{source}: the upper-left 3x3 of camera_to_world is not a rotation (orthonormal, "
            "determinant +1)"
        )
    translation = matrix[:3, 3] * translation_scale - np.array([0.0, 0.0, table_height])
    return TableFrame(rotation, translation, scale, "extrinsics")


@dataclass(frozen=True)
class PlaneOptions:
    """How the table plane is found when no extrinsics are given.

    Attributes:
        threshold: a point this close to a plane lies on it, m (depth noise and all).
        iterations: RANSAC hypotheses per plane.
        min_fraction: the table holds at least this fraction of the cloud's points.
        max_planes: planes tried, largest first.
        under_gap: a plane with at least ``under_fraction`` of its own point count lying
            within this distance below it is cloth on the table (a flat garment's top), not
            the table itself, m.
        under_fraction: see ``under_gap``.
        seed: seeds RANSAC.
    """

    threshold: float = 0.004
    iterations: int = 400
    min_fraction: float = 0.05
    max_planes: int = 3
    under_gap: float = 0.05
    under_fraction: float = 0.2
    seed: int = 0


def find_table(points: np.ndarray, scale: float, options: PlaneOptions, source: str) -> TableFrame:
    """The table frame of a cloud seen from a camera at the cloud's origin, from its table plane.

    The table is the largest plane (RANSAC, then least squares on its points) that has no
    large surface just below it; up is the camera's side. The table frame's x axis is the
    cloud's x axis laid on the table (its y axis where x looks along the normal), its origin
    the foot of the camera on the table: a camera looking straight down with image x to the
    right gives the simulator's frame (x right, y up the image).

    Args:
        points: (N, 3) finite points, input units.
        scale: metres per input unit.
        options: the plane search settings.
        source: names the cloud in errors.

    Raises:
        CloudError: no plane holds ``min_fraction`` of the points, or the camera lies on it.
    """
    p = np.asarray(points, dtype=np.float64) * scale
    rng = np.random.default_rng(options.seed)
    remaining = np.arange(len(p))
    tried = []
    for _ in range(options.max_planes):
        if len(remaining) < max(3, options.min_fraction * len(p)):
            break
        normal, offset, inliers = _ransac_plane(p[remaining], options, rng)
        count = int(inliers.sum())
        if count < options.min_fraction * len(p):
            tried.append(f"the next plane holds {count} points")
            break
        normal, offset = _least_squares_plane(p[remaining[inliers]])
        if abs(offset) <= options.threshold:  # the origin (the camera) lies on the plane
            raise CloudError(
                f"cloud {source}: the camera (the cloud's origin) lies on the table plane: give "
                "the cloud in a camera frame, or pass camera=extrinsics.json"
            )
        if offset < 0:  # the normal points towards the camera: n @ 0 + d > 0
            normal, offset = -normal, -offset
        height = p @ normal + offset  # (N,) m above the plane
        under = int(np.sum((height < -options.threshold) & (height > -options.under_gap)))
        if under < options.under_fraction * count:
            return _frame(normal, offset, scale)
        tried.append(f"a plane of {count} points has {under} points just below it (cloth)")
        remaining = remaining[~inliers]
    raise CloudError(
        f"cloud {source}: no table plane found ({'; '.join(tried) or 'too few points'}; the "
        f"table must hold >= {options.min_fraction:.0%} of the points within "
        f"{options.threshold * 1000:g} mm): is the table in view? Or pass camera=extrinsics.json"
    )


def _ransac_plane(p: np.ndarray, options: PlaneOptions, rng: np.random.Generator):
    """Best plane by inlier count: (3,) unit normal, offset (m) and the (N,) inlier mask."""
    score_on = p if len(p) <= 20_000 else p[rng.choice(len(p), 20_000, replace=False)]
    triples = p[rng.integers(len(p), size=(options.iterations, 3))]  # (I, 3, 3)
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    norm = np.linalg.norm(normals, axis=1)
    good = norm > 1e-12
    normals, triples = normals[good] / norm[good, None], triples[good]
    offsets = -np.einsum("ij,ij->i", normals, triples[:, 0])
    best, best_count = 0, -1
    for start in range(0, len(normals), 64):  # (64, S) distances at a time
        d = np.abs(score_on @ normals[start : start + 64].T + offsets[start : start + 64])
        counts = (d <= options.threshold).sum(axis=0)
        if counts.max() > best_count:
            best, best_count = start + int(counts.argmax()), int(counts.max())
    inliers = np.abs(p @ normals[best] + offsets[best]) <= options.threshold
    return normals[best], float(offsets[best]), inliers


def _least_squares_plane(p: np.ndarray) -> tuple[np.ndarray, float]:
    import trimesh

    centre, normal = trimesh.points.plane_fit(p)
    return normal, float(-normal @ centre)


def _frame(normal: np.ndarray, offset: float, scale: float) -> TableFrame:
    """Table frame of the plane ``normal @ q + offset = 0`` (q in m, input axes)."""
    z = normal / np.linalg.norm(normal)
    axis = np.eye(3)[0] if abs(z[0]) < 0.9 else np.eye(3)[1]
    x = axis - (axis @ z) * z
    x /= np.linalg.norm(x)
    rotation = np.stack([x, np.cross(z, x), z])  # rows: the table axes in input coordinates
    foot = -offset * z  # the origin's foot on the plane, m, input axes
    return TableFrame(rotation, -rotation @ foot, scale, "plane fit")
