"""Reading garment meshes from files: trimesh for .obj/.ply/.off/.stl/.glb/.gltf, OpenUSD
(``usd-core``, the ``ugm[usd]`` extra) for .usd/.usda/.usdc; units to metres.

Every reader returns the whole file as one triangle soup in the file's own units, with the
scene's transforms applied, and what the file says its units are (None where it says nothing).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

TRIMESH_SUFFIXES = (".obj", ".ply", ".off", ".stl", ".glb", ".gltf")
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
SUFFIXES = TRIMESH_SUFFIXES + USD_SUFFIXES
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}  # metres per unit
GARMENT_EXTENT = (0.15, 3.0)  # m: the longest side of a garment's bounding box
_TYPICAL_EXTENT = 0.7  # m: --units auto picks the unit that brings the garment closest to this


class GarmentImportError(ValueError):
    """A mesh file that cannot become a garment; the message names the file and the problem."""


@dataclass
class RawMesh:
    """A file's triangles, in its own units.

    Attributes:
        vertices: (V, 3) float64, file units.
        faces: (F, 3) int64.
        metres_per_unit: what the file declares (glTF: metres by its spec; USD: the stage's
            ``metersPerUnit`` where authored), or None.
        pieces: how many meshes the file held before they were joined.
    """

    vertices: np.ndarray
    faces: np.ndarray
    metres_per_unit: float | None
    pieces: int


def read_mesh(path: Path) -> RawMesh:
    """Reads ``path`` (any of ``SUFFIXES``); GarmentImportError if it cannot."""
    if not path.is_file():
        raise GarmentImportError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix in USD_SUFFIXES:
        raw = _read_usd(path)
    elif suffix in TRIMESH_SUFFIXES:
        raw = _read_trimesh(path)
    else:
        raise GarmentImportError(
            f"{path}: unsupported format {suffix or '(no suffix)'!r}: ugm-import reads "
            f"{', '.join(SUFFIXES)}"
        )
    if len(raw.faces) == 0 or len(raw.vertices) == 0:
        raise GarmentImportError(
            f"{path}: the file holds no triangles ({len(raw.vertices)} vertices, 0 faces; a "
            "point cloud or an empty scene?)"
        )
    if not np.all(np.isfinite(raw.vertices)):
        raise GarmentImportError(f"{path}: some vertex coordinates are NaN or infinite")
    return raw


def _read_trimesh(path: Path) -> RawMesh:
    import trimesh

    try:
        loaded = trimesh.load(str(path), process=False)
    except Exception as err:  # trimesh raises many kinds on a broken file
        raise GarmentImportError(f"{path}: trimesh could not read it: {err}") from err
    if isinstance(loaded, trimesh.Scene):
        meshes = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
    else:
        meshes = [loaded] if isinstance(loaded, trimesh.Trimesh) else []
    meshes = [m for m in meshes if len(m.faces)]
    if not meshes:
        return RawMesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64), None, 0)
    vertices, faces, start = [], [], 0
    for mesh in meshes:
        vertices.append(np.asarray(mesh.vertices, dtype=np.float64))
        faces.append(np.asarray(mesh.faces, dtype=np.int64) + start)
        start += len(mesh.vertices)
    declared = 1.0 if path.suffix.lower() in (".glb", ".gltf") else None  # glTF 2.0: metres
    return RawMesh(np.concatenate(vertices), np.concatenate(faces), declared, len(meshes))


def _read_usd(path: Path) -> RawMesh:
    try:
        from pxr import Usd, UsdGeom
    except ImportError as err:
        raise GarmentImportError(
            f"{path}: reading USD needs OpenUSD: pip install 'ugm[usd]' (usd-core)"
        ) from err
    stage = Usd.Stage.Open(str(path))
    if stage is None:
        raise GarmentImportError(f"{path}: OpenUSD could not open the stage")
    xforms = UsdGeom.XformCache(Usd.TimeCode.Default())
    vertices, faces, start, pieces = [], [], 0, 0
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        if UsdGeom.Imageable(prim).ComputeVisibility() == UsdGeom.Tokens.invisible:
            continue
        points_attr = mesh.GetPointsAttr()
        samples = points_attr.GetTimeSamples()
        time = Usd.TimeCode(samples[0]) if samples else Usd.TimeCode.Default()  # a sim: frame 0
        points = np.asarray(points_attr.Get(time) or [], dtype=np.float64).reshape(-1, 3)
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(time) or [], dtype=np.int64)
        indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(time) or [], dtype=np.int64)
        if len(points) == 0 or len(counts) == 0:
            continue
        if counts.sum() != len(indices) or (len(indices) and indices.max() >= len(points)):
            raise GarmentImportError(f"{path}: mesh {prim.GetPath()} has inconsistent indices")
        matrix = np.asarray(xforms.GetLocalToWorldTransform(prim), dtype=np.float64)
        world = points @ matrix[:3, :3] + matrix[3, :3]  # USD matrices act on row vectors
        vertices.append(world)
        faces.append(_fan_triangles(counts, indices) + start)
        start += len(points)
        pieces += 1
    if not vertices:
        return RawMesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64), None, 0)
    authored = stage.HasAuthoredMetadata(UsdGeom.Tokens.metersPerUnit)
    declared = float(UsdGeom.GetStageMetersPerUnit(stage)) if authored else None
    return RawMesh(np.concatenate(vertices), np.concatenate(faces), declared, pieces)


def _fan_triangles(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """(T, 3) triangles of polygons given as USD face-vertex counts (P,) and indices, each
    polygon split into a fan from its first corner; polygons of fewer than 3 corners dropped."""
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    tris = [
        np.stack(
            [np.full(n - 2, indices[s]), indices[s + 1 : s + n - 1], indices[s + 2 : s + n]], 1
        )
        for s, n in zip(starts, counts, strict=True)
        if n >= 3
    ]
    return np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)


def metres_per_unit(raw: RawMesh, units: str, path: Path) -> float:
    """The scale that takes the file's coordinates to metres: ``units`` one of ``UNITS``, or
    ``"auto"`` (what the file declares, else the unit that gives a garment-sized extent).
    GarmentImportError if the garment's size in metres is absurd."""
    extent = float(np.ptp(raw.vertices, axis=0).max())
    if units == "auto":
        if raw.metres_per_unit is not None and _fits(extent * raw.metres_per_unit):
            scale = raw.metres_per_unit
        else:  # nothing declared, or declared wrong (a glTF in centimetres): the size tells
            fits = {u: s for u, s in UNITS.items() if _fits(extent * s)}
            if not fits:
                raise GarmentImportError(
                    f"{path}: absurd size: its longest side is {extent:.4g} file units, which is "
                    f"no garment in m, cm or mm (a garment is {GARMENT_EXTENT[0]}-"
                    f"{GARMENT_EXTENT[1]} m); is it a garment?"
                )
            scale = min(fits.values(), key=lambda s: abs(np.log(extent * s / _TYPICAL_EXTENT)))
    elif units in UNITS:
        scale = UNITS[units]
    else:
        raise GarmentImportError(f"unknown units {units!r}: valid are auto, {', '.join(UNITS)}")
    if not _fits(extent * scale):
        raise GarmentImportError(
            f"{path}: absurd size: its longest side is {extent * scale:.4g} m at "
            f"{scale:g} m per unit, outside the {GARMENT_EXTENT[0]}-{GARMENT_EXTENT[1]} m of a "
            "garment (pass --units m, cm or mm?)"
        )
    return scale


def _fits(extent_m: float) -> bool:
    return GARMENT_EXTENT[0] <= extent_m <= GARMENT_EXTENT[1]
