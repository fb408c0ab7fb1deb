"""Reading a depth camera's point cloud: .ply (trimesh), .pcd (pypcd4), .npz and .npy (numpy),
and telling metres from millimetres."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["FORMATS", "CloudError", "check_points", "metres_per_unit", "read_cloud"]

FORMATS = (".ply", ".pcd", ".npz", ".npy")

UNITS = {"m": 1.0, "mm": 1.0e-3}

AUTO_MM_SPAN = 20.0
"""``units=auto``: a cloud whose bounding box is wider than this (in its own units) is in
millimetres (no depth camera sees a 20 m wide scene on a table; no garment is 20 mm across)."""


class CloudError(ValueError):
    """A point cloud ugm-act cannot act on; the message names the cloud and what is wrong."""


def read_cloud(path: str | os.PathLike) -> np.ndarray:
    """The points of a point-cloud file, as stored (any frame, any unit).

    .ply: the vertices (of a point cloud or of a mesh), read by trimesh. .pcd (ASCII, binary or
    binary_compressed): fields x, y, z, read by pypcd4; organised clouds keep their NaN points.
    .npz: the array ``points`` (or the file's only array). .npy: the array itself. Arrays may be
    (N, 3) or organised (H, W, 3); more columns than 3 (colour, normals) are dropped.

    Returns:
        (N, 3) float64 points, NaN rows kept (so row ``i`` is the file's point ``i``).

    Raises:
        CloudError: no such file, an unknown suffix, a file that does not parse, or arrays of
            the wrong shape (the message says which).
    """
    path = Path(path)
    if not path.is_file():
        raise CloudError(f"cloud {str(path)!r} does not exist")
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise CloudError(f"cloud {str(path)!r}: unknown format {suffix!r}, valid are {FORMATS}")
    try:
        points = _READERS[suffix](path)
    except CloudError:
        raise
    except Exception as err:
        raise CloudError(f"cloud {str(path)!r} could not be read: {err}") from err
    return _as_xyz(points, str(path))


def _read_ply(path: Path) -> np.ndarray:
    import trimesh

    loaded = trimesh.load(path, process=False)
    if isinstance(loaded, trimesh.Scene):  # trimesh's answer for an empty or multi-part file
        parts = list(loaded.geometry.values())
        if not parts:
            return np.zeros((0, 3))
        return np.concatenate([np.asarray(g.vertices) for g in parts])
    return np.asarray(loaded.vertices)


def _read_pcd(path: Path) -> np.ndarray:
    from pypcd4 import PointCloud

    cloud = PointCloud.from_path(path)
    missing = [f for f in ("x", "y", "z") if f not in cloud.fields]
    if missing:
        raise CloudError(f"cloud {str(path)!r} has no field(s) {missing}: fields {cloud.fields}")
    return cloud.numpy(("x", "y", "z"))


def _read_npz(path: Path) -> np.ndarray:
    with np.load(path, allow_pickle=False) as data:
        if "points" in data.files:
            return data["points"]
        if len(data.files) == 1:
            return data[data.files[0]]
        raise CloudError(
            f"cloud {str(path)!r} holds arrays {data.files}: name the points array 'points'"
        )


def _read_npy(path: Path) -> np.ndarray:
    return np.load(path, allow_pickle=False)


_READERS = {".ply": _read_ply, ".pcd": _read_pcd, ".npz": _read_npz, ".npy": _read_npy}


def _as_xyz(points, source: str) -> np.ndarray:
    a = np.asarray(points)
    if a.dtype.names:  # a structured array (e.g. a .npy written from a PCL-like record)
        if not {"x", "y", "z"} <= set(a.dtype.names):
            raise CloudError(f"cloud {source} has fields {a.dtype.names}, not x, y, z")
        a = np.stack([a["x"], a["y"], a["z"]], axis=-1)
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
        raise CloudError(f"cloud {source}: points must be real numbers, got dtype {a.dtype}")
    if a.ndim == 3:  # organised (H, W, C)
        a = a.reshape(-1, a.shape[-1])
    if a.ndim != 2 or a.shape[1] < 3:
        raise CloudError(f"cloud {source}: points must be (N, 3) or (H, W, 3), got {a.shape}")
    return np.ascontiguousarray(a[:, :3], dtype=np.float64)


def check_points(points, source: str) -> tuple[np.ndarray, np.ndarray]:
    """The cloud as (N, 3) float64 and the (M,) int64 rows of its finite points.

    Raises:
        CloudError: a bad shape, an empty cloud, or one with no finite point.
    """
    a = _as_xyz(points, source)
    if len(a) == 0:
        raise CloudError(f"cloud {source} is empty: no points")
    finite = np.flatnonzero(np.isfinite(a).all(axis=1))
    if len(finite) == 0:
        raise CloudError(f"cloud {source}: all {len(a)} points are NaN or infinite")
    return a, finite


def metres_per_unit(points: np.ndarray, units: str, source: str) -> tuple[float, str]:
    """The scale from the cloud's units to metres, and the unit's name.

    Args:
        points: (N, 3) finite points.
        units: ``"m"``, ``"mm"`` or ``"auto"`` (millimetres when the bounding box is wider than
            :data:`AUTO_MM_SPAN`, else metres).
    """
    if units == "auto":
        span = float(np.max(points.max(axis=0) - points.min(axis=0)))
        units = "mm" if span > AUTO_MM_SPAN else "m"
    if units not in UNITS:
        raise CloudError(f"units={units!r} for cloud {source}: valid are auto, m, mm")
    return UNITS[units], units
